"""Transport benchmark of the node (not a test; run by hand, see node/README.md).

    unshare -n sh -c 'ip link set lo up && exec python tests/python/bench_node.py --points 100000'

Starts `concrete-mps-node bench-publish` (synthetic clouds, no solver) in the
same network namespace, receives with a Cyclone DDS reader woken by a WaitSet,
and prints one JSON line: frames sent / received, publisher late frames,
publish->receive latency (source timestamp to take), points per second.
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import node_helpers as h  # noqa: E402

os.environ.setdefault("CYCLONEDDS_URI", h.CYCLONE_XML)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=10000)
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--seconds", type=float, default=3.0)
    a = ap.parse_args()
    from cyclonedds.core import ReadCondition, SampleState, ViewState, InstanceState, WaitSet
    from cyclonedds.util import duration

    peer = h.Peer(depth=100)
    reader = peer.readers["/concrete/particles"]
    ws = WaitSet(peer.dp)
    ws.attach(ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any))
    proc = subprocess.Popen([str(h.node_bin()), "bench-publish", "--points", str(a.points), "--rate", str(a.rate),
                             "--seconds", str(a.seconds)], stdout=subprocess.PIPE, text=True)
    lat, widths = [], []
    t_first = t_last = None
    deadline = time.time() + a.seconds + 30
    while time.time() < deadline:
        ws.wait(duration(milliseconds=100))
        for s in reader.take(N=100):
            if not hasattr(s, "width"):
                continue  # an invalid sample (the writer went away)
            now = time.time_ns()
            lat.append((now - s.sample_info.source_timestamp) / 1e6)
            widths.append(s.width)
            t_first = t_first or now
            t_last = now
        if proc.poll() is not None and not reader.read(N=1):
            break
    out, _ = proc.communicate(timeout=30)
    pub = json.loads(out.strip().splitlines()[-1])
    lat.sort()
    span = (t_last - t_first) / 1e9 if t_first and t_last and t_last > t_first else float("nan")
    print(json.dumps({
        "points": a.points, "rate_hz": a.rate, "sent": pub["sent"], "received": len(widths),
        "publisher_late_frames": pub["late_frames"], "publish_ms_mean": pub["publish_ms_mean"],
        "encode_ms_mean": pub["encode_ms_mean"],
        "latency_ms_median": lat[len(lat) // 2] if lat else None, "latency_ms_max": lat[-1] if lat else None,
        "received_points_per_s": (len(widths) - 1) * a.points / span if len(widths) > 1 else None,
    }))


if __name__ == "__main__":
    main()
