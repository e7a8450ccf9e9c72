"""MCAP size figures (not a test): python tests/python/mcap_stats.py FILE.mcap

Prints frames, points per frame, raw bytes per point of the particle messages,
the zstd ratio and the file bytes per particle per frame.
"""
import sys, os
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
p=sys.argv[1]
s=make_reader(open(p,'rb')).get_summary()
pts=0; n=0; raw=0; wallraw=0
for sc,ch,m,d in make_reader(open(p,'rb'),decoder_factories=[DecoderFactory()]).iter_decoded_messages():
    if ch.topic=='/concrete/particles': pts+=d.width; n+=1; raw+=len(m.data)
    if ch.topic=='/concrete/walls': wallraw=len(m.data)
comp=sum(ci.compressed_size for ci in s.chunk_indexes); unc=sum(ci.uncompressed_size for ci in s.chunk_indexes)
size=os.path.getsize(p)
print(f"frames {n}, points/frame {pts/n:.0f}, file {size} B, raw particle msgs {raw/pts:.2f} B/point, zstd ratio {unc/comp:.2f}, "
      f"file bytes per particle per frame {size/pts:.2f} (excl. walls' share ~{(size - wallraw*comp/unc)/pts:.2f})")
