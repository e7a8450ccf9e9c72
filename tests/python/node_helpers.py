"""Helpers for the ROS 2 node and MCAP tests.

Every DDS process runs inside a private network namespace that has only
loopback (``unshare -n``): a test calls :func:`in_netns`, which re-executes
this file there (``python node_helpers.py SCENARIO ...``); the scenario starts
the node as a child (so both share the namespace) and talks to it with the
Python ``cyclonedds`` package pinned to ``lo`` with multicast off and peer
127.0.0.1. The scenario prints one JSON object on its last stdout line.
Nothing here sends a packet off the machine.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(os.environ.get("CONCRETE_MPS_ROOT", Path(__file__).resolve().parents[2]))
NODE_BIN = ROOT / "target" / "release" / "concrete-mps-node"

CYCLONE_XML = (
    '<CycloneDDS><Domain Id="any"><General>'
    '<Interfaces><NetworkInterface name="lo"/></Interfaces>'
    "<AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>"
    '<Peers><Peer address="127.0.0.1"/></Peers></Discovery>'
    "</Domain></CycloneDDS>"
)

PARTICLE_FIELDS = [
    ("x", 0, 7, 1),
    ("y", 4, 7, 1),
    ("z", 8, 7, 1),
    ("vx", 12, 7, 1),
    ("vy", 16, 7, 1),
    ("vz", 20, 7, 1),
    ("pressure", 24, 7, 1),
    ("unyielded", 28, 2, 1),
]


def node_bin() -> Path:
    if not NODE_BIN.exists():
        raise RuntimeError(f"{NODE_BIN} is missing: run `cargo build --release -p concrete-mps-node`")
    return NODE_BIN


def coarse_scene(tmp: Path, name: str, spacing: float, replace: dict[str, str] | None = None) -> Path:
    """A copy of an example scene (`name` relative to examples/scenes, e.g.
    "hard/pour-until-full") with a coarser particle spacing (fast tests)."""
    text = (ROOT / "examples" / "scenes" / f"{name}.toml").read_text()
    text = re.sub(r"(?m)^particle_spacing\s*=.*$", f"particle_spacing = {spacing}", text)
    for old, new in (replace or {}).items():
        assert old in text, f"{old!r} not in {name}.toml"
        text = text.replace(old, new)
    p = tmp / f"{Path(name).name}-{spacing}.toml"
    p.write_text(text)
    return p


def in_netns(scenario: str, args: list[str], timeout: float = 90) -> dict:
    """Run a scenario of this file in a fresh network namespace with only lo up."""
    env = dict(os.environ, CYCLONEDDS_URI=CYCLONE_XML, CONCRETE_MPS_ROOT=str(ROOT))
    env.pop("ROS_DOMAIN_ID", None)
    cmd = [
        "unshare", "-n", "sh", "-c",
        'ip link set lo up && exec "$@"', "sh",
        sys.executable, str(Path(__file__).resolve()), scenario, *args,
    ]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
    if r.returncode != 0 or not lines:
        raise AssertionError(
            f"scenario {scenario} failed (rc {r.returncode})\n--- stdout\n{r.stdout}\n--- stderr\n{r.stderr}"
        )
    out = json.loads(lines[-1])
    out["_stderr"] = r.stderr
    return out


# ---------------------------------------------------------------- inside the namespace

def _types():
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import node_msgs

    return node_msgs.PointCloud2, node_msgs.Float64, node_msgs.Clock, node_msgs.Bool


class Peer:
    """A Cyclone DDS participant with readers on the node's topics."""

    def __init__(self, depth: int = 1000):
        from cyclonedds.core import Policy, Qos
        from cyclonedds.domain import DomainParticipant
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration

        PointCloud2, Float64, Clock, Bool = _types()
        self.Float64 = Float64
        self.dp = DomainParticipant(0)
        rel = Policy.Reliability.Reliable(duration(seconds=1))
        keep = Policy.History.KeepLast(depth)
        xcdr1 = Policy.DataRepresentation(use_cdrv0_representation=True)
        q_data = Qos(rel, keep, Policy.Durability.Volatile, xcdr1)
        q_latched = Qos(rel, Policy.History.KeepLast(1), Policy.Durability.TransientLocal, xcdr1)
        q_clock = Qos(Policy.Reliability.BestEffort, keep, Policy.Durability.Volatile, xcdr1)
        q_state = Qos(rel, keep, Policy.Durability.TransientLocal, xcdr1)

        self.readers = {
            "/concrete/particles": DataReader(self.dp, Topic(self.dp, "rt/concrete/particles", PointCloud2), qos=q_data),
            "/concrete/flow_distance": DataReader(self.dp, Topic(self.dp, "rt/concrete/flow_distance", Float64), qos=q_data),
            "/concrete/walls": DataReader(self.dp, Topic(self.dp, "rt/concrete/walls", PointCloud2), qos=q_latched),
            "/clock": DataReader(self.dp, Topic(self.dp, "rt/clock", Clock), qos=q_clock),
            "/concrete/inlet_blocked": DataReader(
                self.dp, Topic(self.dp, "rt/concrete/inlet_blocked", Bool), qos=q_state),
        }
        self._pour_writer = None
        self._writer_args = (DataWriter, Topic, Qos(rel, Policy.History.KeepLast(10), Policy.Durability.Volatile, xcdr1))
        self.received: dict[str, list] = {k: [] for k in self.readers}

    def pour_writer(self):
        if self._pour_writer is None:
            DataWriter, Topic, q = self._writer_args
            self._pour_writer = DataWriter(self.dp, Topic(self.dp, "rt/concrete/pour_rate", self.Float64), qos=q)
        return self._pour_writer

    def publish_malformed_pour(self):
        """A one-byte message with the type name of Float64, from a second participant."""
        from cyclonedds.core import Policy, Qos
        from cyclonedds.domain import DomainParticipant
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration

        import node_msgs

        if not hasattr(self, "_bad"):
            dp = DomainParticipant(0)
            q = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(10),
                    Policy.DataRepresentation(use_cdrv0_representation=True))
            self._bad = (dp, DataWriter(dp, Topic(dp, "rt/concrete/pour_rate", node_msgs.BadFloat64), qos=q))
            time.sleep(0.5)  # discovery
        self._bad[1].write(node_msgs.BadFloat64(data=7))

    def late_walls(self, wait: float = 3.0) -> list:
        """A new transient-local reader on /concrete/walls, created now: what it gets."""
        from cyclonedds.core import Policy, Qos
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration

        PointCloud2, _, _, _ = _types()
        q = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(1),
                Policy.Durability.TransientLocal, Policy.DataRepresentation(use_cdrv0_representation=True))
        r = DataReader(self.dp, self.readers["/concrete/walls"].topic, qos=q)
        got = []
        t_end = time.time() + wait
        while time.time() < t_end and not got:
            got += [s for s in r.take(N=10) if hasattr(s, "width")]
            time.sleep(0.02)
        return got

    def publish_pour(self, rate: float):
        self.pour_writer().write(self.Float64(data=float(rate)))

    def poll(self) -> int:
        n = 0
        now = time.time_ns()
        for topic, r in self.readers.items():
            for s in r.take(N=1000):
                if s is None or not getattr(s.sample_info, "valid_data", True):
                    continue
                self.received[topic].append((now, s.sample_info.source_timestamp, s))
                n += 1
        return n


def cloud_summary(msg, recv_ns: int | None = None, src_ns: int | None = None) -> dict:
    import numpy as np

    data = bytes(msg.data)
    d = {
        "stamp_ns": msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
        "frame_id": msg.header.frame_id,
        "height": msg.height,
        "width": msg.width,
        "fields": [(f.name, f.offset, f.datatype, f.count) for f in msg.fields],
        "is_bigendian": msg.is_bigendian,
        "point_step": msg.point_step,
        "row_step": msg.row_step,
        "data_len": len(data),
        "is_dense": msg.is_dense,
        "sha": hashlib.sha256(data).hexdigest(),
    }
    if recv_ns is not None and src_ns is not None:
        d["latency_ms"] = (recv_ns - src_ns) / 1e6
    if msg.point_step and len(data) == msg.point_step * msg.width and msg.width > 0:
        n = msg.width
        arr = np.frombuffer(data, dtype=np.uint8).reshape(n, msg.point_step)
        xyz = arr[:, 0:12].copy().view("<f4").reshape(n, 3)
        d["min"] = xyz.min(axis=0).tolist()
        d["max"] = xyz.max(axis=0).tolist()
        d["finite"] = bool(np.isfinite(xyz).all())
        if msg.point_step == 29:
            d["unyielded_values"] = sorted(set(arr[:, 28].tolist()))
            rest = arr[:, 12:28].copy().view("<f4")
            d["finite"] = d["finite"] and bool(np.isfinite(rest).all())
    return d


def _start_node(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([str(node_bin()), *args], stdout=subprocess.PIPE, stderr=open(log, "w"), text=True)


def _finish(proc: subprocess.Popen, timeout: float = 30) -> tuple[int, str]:
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return proc.returncode, out


def scenario_particles(a) -> dict:
    """Subscribe to everything the node publishes during a short run."""
    peer = Peer()
    log = Path(a.log)
    args = ["run", "--scene", a.scene, "--duration", str(a.duration), "--rate", str(a.rate),
            "--wait-for-subscriber", "15"]
    if a.mcap:
        args += ["--mcap", a.mcap]
    if a.realtime_factor:
        args += ["--realtime-factor", str(a.realtime_factor)]
    proc = _start_node(args, log)
    deadline = time.time() + a.timeout
    while proc.poll() is None and time.time() < deadline:
        peer.poll()
        time.sleep(0.005)
    rc, out = _finish(proc)
    time.sleep(0.3)
    peer.poll()
    res = {
        "rc": rc,
        "node_stdout": out,
        "node_stderr": log.read_text(),
        "particles": [cloud_summary(s, r, src) for r, src, s in peer.received["/concrete/particles"]],
        "walls": [cloud_summary(s) for _, _, s in peer.received["/concrete/walls"]],
        "flow": [s.data for _, _, s in peer.received["/concrete/flow_distance"]],
        "clock": [s.clock.sec * 1_000_000_000 + s.clock.nanosec for _, _, s in peer.received["/clock"]],
        "inlet_blocked": [bool(s.data) for _, _, s in peer.received["/concrete/inlet_blocked"]],
    }
    return res


def scenario_pour(a) -> dict:
    """Drive /concrete/pour_rate: 0, then a pour, then bad values, then 0 again."""
    peer = Peer()
    log = Path(a.log)
    proc = _start_node(["run", "--scene", a.scene, "--duration", "60", "--rate", "10",
                        "--wait-for-subscriber", "15"], log)
    series = []
    phase = "wait"

    def pump(seconds: float, rate: float | None, label: str):
        nonlocal phase
        phase = label
        t_end = time.time() + seconds
        next_pub = 0.0
        while time.time() < t_end and proc.poll() is None:
            if rate is not None and time.time() >= next_pub:
                peer.publish_pour(rate)
                next_pub = time.time() + 0.1
            peer.poll()
            for recv, _, s in peer.received["/concrete/particles"][len(series):]:
                series.append({"phase": phase, "wall": recv / 1e9, "count": s.width})
            time.sleep(0.01)

    # Wait for the node to be publishing and to have matched our writer.
    t0 = time.time()
    while not peer.received["/concrete/particles"] and time.time() - t0 < 20 and proc.poll() is None:
        peer.poll()
        time.sleep(0.01)
    peer.pour_writer()
    pump(1.0, 0.0, "off")
    pump(a.pour_seconds, a.pour_rate, "pour")
    pump(0.5, float("nan"), "nan")
    pump(0.3, -1.0, "negative")
    pump(0.3, 1e3, "too fast")  # 1e3 m3/s: far past 10 m/s through the nozzle
    peer.publish_malformed_pour()
    pump(0.3, None, "malformed")
    pump(0.5, 0.0, "settle")
    pump(1.5, 0.0, "stopped")
    late = peer.late_walls()
    proc.send_signal(2)  # Ctrl-C
    rc, out = _finish(proc)
    peer.poll()
    flows = [(recv / 1e9, s.data) for recv, _, s in peer.received["/concrete/flow_distance"]]
    return {"rc": rc, "node_stdout": out, "node_stderr": log.read_text(), "series": series, "flow": flows,
            "late_walls": [cloud_summary(s) for s in late]}


def scenario_replay(a) -> dict:
    """Receive what `replay` republishes."""
    peer = Peer()
    log = Path(a.log)
    proc = _start_node(["replay", a.file, "--rate", str(a.rate), "--wait-for-subscriber", "15"], log)
    deadline = time.time() + a.timeout
    while proc.poll() is None and time.time() < deadline:
        peer.poll()
        time.sleep(0.005)
    rc, out = _finish(proc)
    time.sleep(0.3)
    peer.poll()
    return {
        "rc": rc,
        "node_stdout": out,
        "node_stderr": log.read_text(),
        "particles": [cloud_summary(s) for _, _, s in peer.received["/concrete/particles"]],
        "walls": [cloud_summary(s) for _, _, s in peer.received["/concrete/walls"]],
        "flow": [s.data for _, _, s in peer.received["/concrete/flow_distance"]],
        "clock": [s.clock.sec * 1_000_000_000 + s.clock.nanosec for _, _, s in peer.received["/clock"]],
        "inlet_blocked": [bool(s.data) for _, _, s in peer.received["/concrete/inlet_blocked"]],
    }


def scenario_params(a) -> dict:
    """Set parameters through the node's parameter services (ros2-client client: `param set`)."""
    log = Path(a.log)
    args = ["run", "--scene", a.scene, "--duration", "30", "--rate", "10"]
    if a.mcap:
        args += ["--mcap", a.mcap]
    proc = _start_node(args, log)
    steps = []

    def param(*args):
        r = subprocess.run([str(node_bin()), "param", "--timeout", "15", *args], capture_output=True, text=True, timeout=40)
        steps.append({"args": list(args), "rc": r.returncode, "stdout": r.stdout, "stderr": r.stderr})
        return r

    param("get", "yield_stress", "plastic_viscosity", "density", "scene", "publish_rate", "frame_id", "realtime_factor")
    param("set", "yield_stress", "42.5")
    param("get", "yield_stress")
    param("set", "yield_stress", "-5")
    param("set", "yield_stress", "nan")
    param("set", "plastic_viscosity", "0")
    param("set", "publish_rate", "-1")
    param("get", "yield_stress", "plastic_viscosity")
    time.sleep(0.5)
    alive = proc.poll() is None
    proc.send_signal(15)  # SIGTERM
    rc, out = _finish(proc)
    return {"rc": rc, "alive_after_bad_values": alive, "steps": steps, "node_stdout": out,
            "node_stderr": log.read_text()}


def scenario_long_frame(a) -> dict:
    """Ctrl-C while the node computes one long frame (--rate 0.02: 50 simulated s a frame)."""
    log = Path(a.log)
    proc = _start_node(["run", "--scene", a.scene, "--rate", "0.02", "--mcap", a.mcap], log)
    time.sleep(a.wait)
    proc.send_signal(2)
    t0 = time.time()
    rc, out = _finish(proc, timeout=60)
    return {"rc": rc, "waited_s": time.time() - t0, "node_stdout": out, "node_stderr": log.read_text()}


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="scenario", required=True)
    p = sub.add_parser("particles")
    p.add_argument("--scene", required=True)
    p.add_argument("--duration", type=float, default=1.0)
    p.add_argument("--rate", type=float, default=10.0)
    p.add_argument("--realtime-factor", type=float, default=0.0)
    p.add_argument("--mcap", default="")
    p.add_argument("--log", required=True)
    p.add_argument("--timeout", type=float, default=45)
    p = sub.add_parser("pour")
    p.add_argument("--scene", required=True)
    p.add_argument("--pour-rate", type=float, default=4e-3)
    p.add_argument("--pour-seconds", type=float, default=2.5)
    p.add_argument("--log", required=True)
    p = sub.add_parser("replay")
    p.add_argument("--file", required=True)
    p.add_argument("--rate", type=float, default=2.0)
    p.add_argument("--log", required=True)
    p.add_argument("--timeout", type=float, default=45)
    p = sub.add_parser("params")
    p.add_argument("--scene", required=True)
    p.add_argument("--mcap", default="")
    p.add_argument("--log", required=True)
    p = sub.add_parser("long_frame")
    p.add_argument("--scene", required=True)
    p.add_argument("--mcap", required=True)
    p.add_argument("--wait", type=float, default=2.0)
    p.add_argument("--log", required=True)
    a = ap.parse_args()
    fn = {"particles": scenario_particles, "pour": scenario_pour, "replay": scenario_replay,
          "params": scenario_params, "long_frame": scenario_long_frame}[a.scenario]
    print(json.dumps(fn(a)))


if __name__ == "__main__":
    main()
