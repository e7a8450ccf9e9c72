"""The ROS 2 node seen from an independent DDS implementation (Cyclone DDS).

Every test runs its DDS processes in a private network namespace with only
loopback (see node_helpers.in_netns); nothing leaves the machine.
"""

import json
import math
import re
import statistics

import node_helpers as h


def _particle_count(stderr: str) -> int:
    m = re.search(r"\((\d+) particles, 2D\)", stderr)
    assert m, stderr
    return int(m.group(1))


def test_particles_reach_a_cyclone_subscriber(tmp_path):
    # hydrostatic: a tank at rest, so the particle count stays that of the scene.
    scene = h.coarse_scene(tmp_path, "hydrostatic", 0.02)
    # 0.6 s: the physics on main blows this tank up after ~0.8 s (reported to the lead);
    # this test is about the transport.
    r = h.in_netns("particles", ["--scene", str(scene), "--duration", "0.6", "--rate", "10",
                                 "--log", str(tmp_path / "node.log")])
    assert r["rc"] == 0, r["node_stderr"]
    n = _particle_count(r["node_stderr"])
    assert n > 50
    clouds = r["particles"]
    # Reliable QoS and the node waits for our reader: every frame arrives.
    assert len(clouds) == 6, (len(clouds), r["node_stderr"])
    assert len(r["walls"]) == 1, "walls are published once, latched"
    walls = r["walls"][0]
    assert walls["point_step"] == 12 and walls["width"] > 0
    assert [f[0] for f in walls["fields"]] == ["x", "y", "z"]
    for k, c in enumerate(clouds):
        assert [tuple(f) for f in c["fields"]] == h.PARTICLE_FIELDS
        assert c["point_step"] == 29
        assert c["height"] == 1 and c["is_dense"] and not c["is_bigendian"]
        assert c["width"] == n, "one point per concrete particle"
        assert c["row_step"] == 29 * n and c["data_len"] == 29 * n
        assert c["frame_id"] == "concrete"
        assert c["stamp_ns"] == (k + 1) * 100_000_000, "stamp = simulated time"
        assert c["finite"]
        assert set(c["unyielded_values"]) <= {0, 1}
        # Every point inside the apparatus (the bounding box of the wall particles).
        for ax in range(2):
            assert walls["min"][ax] <= c["min"][ax] and c["max"][ax] <= walls["max"][ax], (ax, c, walls)
        assert c["min"][2] == 0.0 and c["max"][2] == 0.0, "z = 0 in 2D"
    assert len(r["flow"]) == 6 and all(math.isfinite(v) and v >= 0 for v in r["flow"])
    assert r["flow"] == sorted(r["flow"]), "flow distance never decreases"
    assert r["clock"] == [c["stamp_ns"] for c in clouds]
    assert r["inlet_blocked"] == [False] * 6, "a tank has no inlet to block"
    # the run's summary line (stdout) says what was lost: nothing, in this tank
    summary = json.loads(r["node_stdout"].strip().splitlines()[-1])
    assert summary["escaped_particles"] == 0 and summary["blocked_at_walls"] == 0, summary
    assert summary["inlet_blocked"] is False
    assert summary["frames"] == 6
    lat = [c["latency_ms"] for c in clouds]
    print(f"publish->receive latency over loopback: median {statistics.median(lat):.2f} ms, max {max(lat):.2f} ms "
          f"({n} points)")


def test_a_full_formwork_is_published_on_inlet_blocked(tmp_path):
    # the hard case pour-until-full at 3 cm: 0.15 m x 0.15 m of formwork under a
    # nozzle pouring 0.02 m3/s is full after about 0.2 s of the 0.8 s run
    scene = h.coarse_scene(tmp_path, "hard/pour-until-full", 0.03)
    r = h.in_netns("particles", ["--scene", str(scene), "--duration", "0.8", "--rate", "10",
                                 "--log", str(tmp_path / "node.log")])
    assert r["rc"] == 0, r["node_stderr"]
    blocked = r["inlet_blocked"]
    counts = [c["width"] for c in r["particles"]]
    # 8 frames; a reader that matches late may miss the first (as the replay test allows)
    assert 6 <= len(blocked) <= 8 and 6 <= len(counts) <= 8, (blocked, counts)
    assert blocked[-4:] == [True] * 4, blocked
    assert len(set(counts[-4:])) == 1, ("concrete placed into the full formwork", counts)
    assert "the formwork is full at the nozzle: the pour waits" in r["node_stderr"], r["node_stderr"]
    summary = json.loads(r["node_stdout"].strip().splitlines()[-1])
    assert summary["inlet_blocked"] is True, summary


def test_pour_rate_topic_drives_the_inflow(tmp_path):
    # channel-pour with its own pour switched off: only the topic pours.
    scene = h.coarse_scene(tmp_path, "channel-pour", 0.02, {"rate = 2.0e-3": "rate = 0.0"})
    r = h.in_netns("pour", ["--scene", str(scene), "--log", str(tmp_path / "node.log")], timeout=90)
    assert r["rc"] == 0, r["node_stderr"]
    err = r["node_stderr"]
    series = r["series"]
    by = {p: [s["count"] for s in series if s["phase"] == p] for p in ("off", "pour", "settle", "stopped")}
    assert by["off"] and max(by["off"]) == 0, "no inflow before a pour rate arrives"
    assert by["pour"] and by["pour"][-1] > 20, by["pour"]
    assert by["pour"] == sorted(by["pour"]), "the count grows while pouring"
    # Malformed values are refused with a reason; the node keeps running.
    assert "pour_rate refused" in err and "must be a finite number" in err and "must be >= 0" in err, err
    assert "m/s through this scene's nozzle), got 1000" in err, err
    assert "unreadable message" in err, err
    # Pour rate 0: the inflow stops.
    assert by["stopped"], "node still publishing after the bad values"
    assert min(by["stopped"]) == max(by["stopped"]), by["stopped"]
    assert by["stopped"][0] >= by["pour"][-1]
    # The flow distance grew during the pour.
    flows = [v for _, v in r["flow"]]
    assert flows[0] == 0.0 and max(flows) > 0.05, flows[-5:]
    # The walls are latched: a subscriber that joins late still gets them.
    assert len(r["late_walls"]) == 1 and r["late_walls"][0]["point_step"] == 12, r["late_walls"]
    # Ctrl-C stops it cleanly.
    assert "stopping (signal)" in err


def test_parameters_through_the_parameter_service(tmp_path):
    scene = h.coarse_scene(tmp_path, "channel-pour", 0.02)
    mcap = tmp_path / "params.mcap"
    r = h.in_netns("params", ["--scene", str(scene), "--log", str(tmp_path / "node.log"), "--mcap", str(mcap)],
                   timeout=120)
    steps = r["steps"]
    get_all = steps[0]
    assert get_all["rc"] == 0, get_all
    assert "yield_stress=Double(125.0)" in get_all["stdout"]
    assert "plastic_viscosity=Double(50.0)" in get_all["stdout"]
    assert "density=Double(2300.0)" in get_all["stdout"]
    assert f'scene=String("{scene}")' in get_all["stdout"]
    assert "publish_rate=Double(10.0)" in get_all["stdout"]
    assert 'frame_id=String("concrete")' in get_all["stdout"]
    assert "realtime_factor=Double(1.0)" in get_all["stdout"]
    set_ok, get_new, neg, nan, visc0, rate_neg, get_after = steps[1:8]
    assert set_ok["rc"] == 0 and "successful=true" in set_ok["stdout"], set_ok
    assert "yield_stress=Double(42.5)" in get_new["stdout"], get_new
    for refused, why in ((neg, "must lie in [0, 1e6] Pa, got -5"), (nan, "finite"),
                        (visc0, "must lie in [1e-6, 1e9] Pa s, got 0"), (rate_neg, "> 0")):
        assert refused["rc"] != 0 and "successful=false" in refused["stdout"], refused
        assert why in refused["stdout"], refused
    assert "yield_stress=Double(42.5)" in get_after["stdout"], "a refused value leaves the parameter as it was"
    assert "plastic_viscosity=Double(50.0)" in get_after["stdout"]
    assert r["alive_after_bad_values"]
    # The node applied the accepted value to the simulation.
    assert "parameter yield_stress = Double(42.5) applied" in r["node_stderr"]
    # SIGTERM: clean stop, the MCAP file is finished (it has its summary).
    assert r["rc"] == 0, r["node_stderr"]
    assert "stopping (signal)" in r["node_stderr"]
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count > 0


def test_ctrl_c_inside_a_long_frame_stops_promptly_and_records_the_state(tmp_path):
    # At --rate 0.02 a frame is 50 simulated seconds in one advance: Ctrl-C used to wait
    # for it (69 s at 0.01 Hz on lflow). Now the node looks at the signal every 0.1 s of
    # simulated time, publishes and records the state it reached, and finishes the file.
    mcap = tmp_path / "long.mcap"
    r = h.in_netns("long_frame", ["--scene", "lflow", "--mcap", str(mcap), "--wait", "2",
                                  "--log", str(tmp_path / "node.log")], timeout=120)
    assert r["rc"] == 0, r["node_stderr"]
    assert r["waited_s"] < 10, r
    assert "inside a frame" in r["node_stderr"], r["node_stderr"]
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:
        times = [m.log_time for _, ch, m in make_reader(f).iter_messages() if ch.topic == "/concrete/particles"]
    assert len(times) == 1 and 0 < times[0] < 50e9, times
