"""MCAP files of concrete-mps read by independent readers: Python `mcap` +
`mcap-ros2-support`, and `rosbags` (AnyReader); `replay` seen from Cyclone DDS."""

import hashlib
import subprocess
from collections import Counter
from pathlib import Path

import pytest

import node_helpers as h

TOPICS = {
    "/concrete/particles": "sensor_msgs/msg/PointCloud2",
    "/concrete/flow_distance": "std_msgs/msg/Float64",
    "/concrete/walls": "sensor_msgs/msg/PointCloud2",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/concrete/inlet_blocked": "std_msgs/msg/Bool",
}


def check_mcap(path: Path, frames: int) -> list:
    """Decode every message with both readers; return the particle messages (mcap reader)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()} == TOPICS
        for c in summary.channels.values():
            assert c.message_encoding == "cdr"
            assert summary.schemas[c.schema_id].encoding == "ros2msg"
        pc2 = next(s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/PointCloud2").data.decode()
        for dep in ("std_msgs/Header", "builtin_interfaces/Time", "sensor_msgs/PointField"):
            assert f"{'=' * 80}\nMSG: {dep}\n" in pc2
        assert summary.chunk_indexes and all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        counts = Counter()
        last = {}
        last_any = -1
        particles = []
        blocked = []
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            assert message.log_time >= last_any, "log times never go back"
            last_any = message.log_time
            if channel.topic in last:
                assert message.log_time > last[channel.topic], "timestamps increase per topic"
            last[channel.topic] = message.log_time
            if channel.topic in ("/concrete/particles", "/concrete/walls"):
                stamp = decoded.header.stamp.sec * 1_000_000_000 + decoded.header.stamp.nanosec
                assert stamp == message.log_time, "log time = simulated time = stamp"
                assert decoded.height == 1 and decoded.is_dense and not decoded.is_bigendian
                assert len(decoded.data) == decoded.point_step * decoded.width == decoded.row_step
                assert decoded.header.frame_id == "concrete"
            if channel.topic == "/concrete/particles":
                assert decoded.point_step == 29
                assert [(f.name, f.offset, f.datatype, f.count) for f in decoded.fields] == h.PARTICLE_FIELDS
                particles.append((message.log_time, decoded.width, hashlib.sha256(bytes(decoded.data)).hexdigest()))
            if channel.topic == "/clock":
                assert decoded.clock.sec * 1_000_000_000 + decoded.clock.nanosec == message.log_time
            if channel.topic == "/concrete/inlet_blocked":
                # a bool, not an integer that compares equal to one (a uint8 schema would)
                assert isinstance(decoded.data, bool), type(decoded.data)
                blocked.append(decoded.data)
        expected = {"/concrete/particles": frames, "/concrete/flow_distance": frames, "/clock": frames,
                    "/concrete/inlet_blocked": frames, "/concrete/walls": 1}
        assert dict(counts) == expected
        assert summary.statistics.message_count == sum(expected.values())

    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as r:
        assert {c.topic: c.msgtype for c in r.connections} == TOPICS
        n = Counter()
        last = {}
        for conn, ts, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            n[conn.topic] += 1
            assert ts > last.get(conn.topic, -1)
            last[conn.topic] = ts
            if conn.topic == "/concrete/particles":
                assert msg.point_step == 29 and len(msg.data) == 29 * msg.width
            if conn.topic == "/concrete/flow_distance":
                assert msg.data >= 0.0
            if conn.topic == "/concrete/inlet_blocked":
                assert msg.data == blocked[n[conn.topic] - 1]
        assert dict(n) == expected
    return particles


def test_record_module_writes_readable_mcap(tmp_path):
    """concrete_mps::record used directly (no DDS): `concrete-mps-node record`."""
    scene = h.coarse_scene(tmp_path, "channel-pour", 0.02)
    out = tmp_path / "direct.mcap"
    r = subprocess.run([str(h.node_bin()), "record", "--scene", str(scene), "--mcap", str(out),
                        "--duration", "0.5", "--frame-dt", "0.05"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    parts = check_mcap(out, frames=11)  # t = 0, 0.05, ..., 0.5
    assert [t for t, _, _ in parts] == [k * 50_000_000 for k in range(11)]
    size = out.stat().st_size
    points = sum(w for _, w, _ in parts)
    print(f"direct record: {size} bytes, {points} points in {len(parts)} frames")


def test_record_fails_clearly_on_unwritable_path(tmp_path):
    r = subprocess.run([str(h.node_bin()), "record", "--scene", "lflow", "--mcap", "/nonexistent-dir/x.mcap"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode != 0
    assert "/nonexistent-dir/x.mcap" in r.stderr and "No such file" in r.stderr, r.stderr


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_full_disk_is_a_clear_error_naming_the_cause(tmp_path):
    # /dev/full opens, and every write fails with ENOSPC: the first chunk or header write
    r = subprocess.run([str(h.node_bin()), "record", "--scene", "lflow", "--mcap", "/dev/full"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert "/dev/full" in r.stderr and "No space left on device" in r.stderr, r.stderr
    cli = h.ROOT / "target" / "release" / "concrete-mps"
    out = tmp_path / "run"
    r = subprocess.run([str(cli), "run", "lflow", "--end-time", "0.05", "--no-plots", "--quiet",
                        "--out", str(out), "--mcap", "/dev/full"], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert "No space left on device" in r.stderr, r.stderr


def test_cli_run_mcap(tmp_path):
    """`concrete-mps run --mcap FILE` (the lead's CLI) writes the same kind of file."""
    cli = h.ROOT / "target" / "release" / "concrete-mps"
    if not cli.exists():
        pytest.skip("concrete-mps CLI not built")
    help_text = subprocess.run([str(cli), "run", "--help"], capture_output=True, text=True).stdout
    if "--mcap" not in help_text:
        pytest.skip("the CLI has no --mcap yet")
    scene = h.coarse_scene(tmp_path, "channel-pour", 0.02)
    out = tmp_path / "cli.mcap"
    r = subprocess.run([str(cli), "run", str(scene), "--mcap", str(out), "--end-time", "0.3"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    if r.returncode != 0:
        r = subprocess.run([str(cli), "run", "--scene", str(scene), "--mcap", str(out)],
                           capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    from mcap.reader import make_reader

    with open(out, "rb") as f:
        frames = make_reader(f).get_summary().statistics.channel_message_counts
    n = max(frames.values())
    check_mcap(out, frames=n)


def test_node_run_mcap_and_replay(tmp_path):
    """A node run recorded to MCAP holds exactly what went out on DDS; replay republishes it."""
    scene = h.coarse_scene(tmp_path, "channel-pour", 0.02)
    rec = tmp_path / "node.mcap"
    r = h.in_netns("particles", ["--scene", str(scene), "--duration", "1.0", "--rate", "20",
                                 "--mcap", str(rec), "--log", str(tmp_path / "node.log")])
    assert r["rc"] == 0, r["node_stderr"]
    parts = check_mcap(rec, frames=20)
    live = [(c["stamp_ns"], c["width"], c["sha"]) for c in r["particles"]]
    # Under load a reliable reader can still be matching when the first frame
    # goes out; what it receives must be the recorded frames, in order, with at
    # most the first two missing.
    assert len(live) >= len(parts) - 2, (len(live), len(parts))
    assert live == parts[len(parts) - len(live):], "the recorded particle messages are the published ones"
    assert r["flow"] and r["flow"][-1] > 0

    # Replay (twice as fast) to a fresh Cyclone subscriber: same count, same content.
    p = h.in_netns("replay", ["--file", str(rec), "--rate", "2", "--log", str(tmp_path / "replay.log")])
    assert p["rc"] == 0, p["node_stderr"]
    got = [(c["stamp_ns"], c["width"], c["sha"]) for c in p["particles"]]
    assert len(got) >= len(parts) - 2, (len(got), len(parts))
    assert got == parts[len(parts) - len(got):]
    assert len(p["walls"]) == 1 and len(p["flow"]) >= 18 and len(p["clock"]) >= 18
    assert p["flow"] == r["flow"][len(r["flow"]) - len(p["flow"]):] or r["flow"] == p["flow"][len(p["flow"]) - len(r["flow"]):]
    assert p["clock"] == [t for t, _, _ in parts][len(parts) - len(p["clock"]):]
    assert '"published":81' in p["node_stdout"]
    assert p["inlet_blocked"] == r["inlet_blocked"][len(r["inlet_blocked"]) - len(p["inlet_blocked"]):]


def test_killed_node_leaves_completed_chunks_readable(tmp_path):
    """kill -9 mid-run: no summary, but every completed chunk decodes."""
    scene = h.coarse_scene(tmp_path, "hydrostatic", 0.02)
    out = tmp_path / "killed.mcap"
    script = (f"{h.node_bin()} run --scene {scene} --rate 20 --mcap {out} --mcap-chunk-kib 16 2>/dev/null & "
              "sleep 2.5; kill -9 $!; wait")
    subprocess.run(["unshare", "-n", "sh", "-c", "ip link set lo up && " + script], timeout=60, check=False)
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader
    from mcap_ros2.decoder import DecoderFactory

    decode = DecoderFactory()
    counts = Counter()
    with open(out, "rb") as f:
        reader = NonSeekingReader(f, decoder_factories=[decode])
        try:
            # In file order (log-time order would read everything before yielding).
            for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
                counts[channel.topic] += 1
        except (McapError, EOFError, ValueError) as e:  # the torn tail
            print(f"stopped at the torn tail: {type(e).__name__}: {e}")
    assert counts["/concrete/walls"] == 1
    assert counts["/concrete/particles"] >= 5, counts
