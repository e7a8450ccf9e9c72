"""3D scenes (issue 8) through the FMU (fmpy) and the ROS 2 node (Cyclone DDS).

The FMU and the node take a 3D scene unchanged: the FMU by its `scene`
parameter (a built-in name), the node by `--scene`. Coarse spacings and a few
tenths of a simulated second keep this file at seconds.
"""

import math
import re
import sys
from pathlib import Path

import pytest
from fmpy import extract, read_model_description, simulate_fmu

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fmu_helpers import Slave, fmu_path  # noqa: E402
import node_helpers as h  # noqa: E402

SPACING_3D = 0.03  # m: ~200 concrete particles in the slump cone


@pytest.fixture(scope="module")
def fmu_file():
    p = fmu_path()
    if not p.is_file():
        pytest.fail(f"{p} missing: run `cargo run --release -p concrete-mps-fmu --bin package-fmu`")
    return str(p)


@pytest.fixture(scope="module")
def slave(fmu_file, tmp_path_factory):
    md = read_model_description(fmu_file)
    d = extract(fmu_file, unzipdir=str(tmp_path_factory.mktemp("fmu3d") / "ConcreteMPS"))
    made = []

    def make(name="three-d"):
        s = Slave(d, md, name=name)
        made.append(s)
        return s

    yield make
    for s in made:
        s.free()


def test_fmu_runs_the_slump_flow_scene(slave):
    """slump-flow through the `scene` parameter: the spread starts at the cone's
    200 mm base and grows once the cone is lifted; outputs stay finite."""
    s = slave()
    s.init(scene="slump-flow", particle_spacing=SPACING_3D, pour_rate=0.0)
    n0 = s.fmu.getInteger([s.vr["particle_count"]])[0]
    d0 = s.get("spread_diameter")
    assert n0 > 100, n0
    assert abs(d0 - 0.2) < SPACING_3D, d0
    s.advance(0.4, 0.1)
    d1 = s.get("spread_diameter")
    assert d1 > d0 + 0.05, (d0, d1)
    out = s.outputs()
    assert all(math.isfinite(v) for v in out[:4]), out
    assert s.fmu.getInteger([s.vr["particle_count"]])[0] == n0, "nothing escapes the plate this early"
    assert 0.0 < s.get("flow_distance") < 0.45


def test_fmu_simulates_the_formwork_pour(fmu_file):
    """formwork-pour with fmpy's simulate_fmu, the pour rate from the input: the
    poured volume follows the 3D square nozzle's rate (m3/s, no width factor)."""
    rate = 4.0e-3
    r = simulate_fmu(fmu_file, stop_time=0.4, output_interval=0.1,
                     start_values={"scene": "formwork-pour", "particle_spacing": 0.04, "pour_rate": rate},
                     output=["poured_volume", "particle_count", "flow_distance", "spread_diameter"])
    poured = r["poured_volume"][-1]
    assert abs(poured - rate * 0.4) < 0.05 * rate * 0.4, poured
    assert r["particle_count"][-1] > 0
    assert r["spread_diameter"][-1] == 0.0, "no spread centre in this scene"
    assert all(math.isfinite(v) for v in r["flow_distance"])


def test_node_publishes_3d_clouds_with_real_z(tmp_path):
    scene = h.coarse_scene(tmp_path, "slump-flow", SPACING_3D)
    r = h.in_netns("particles", ["--scene", str(scene), "--duration", "0.3", "--rate", "10",
                                 "--log", str(tmp_path / "node.log")])
    assert r["rc"] == 0, r["node_stderr"]
    m = re.search(r"\((\d+) particles, 3D\)", r["node_stderr"])
    assert m, r["node_stderr"]
    n = int(m.group(1))
    clouds = r["particles"]
    assert len(clouds) == 3, (len(clouds), r["node_stderr"])
    walls = r["walls"][0]
    # The plate: its wall and dummy layers lie below z = 0.
    assert walls["max"][2] < 0.0 and walls["min"][2] > -0.1
    for c in clouds:
        assert c["width"] == n and c["finite"]
        assert c["fields"] == [list(f) for f in h.PARTICLE_FIELDS] or \
            [tuple(f) for f in c["fields"]] == h.PARTICLE_FIELDS
        # Real z: the points do not share one z. (At this coarse spacing a particle
        # at the running edge dips to the plate's surface, half a spacing below its
        # initial row: measured -1e-4 m; none goes deeper.)
        assert c["min"][2] > -0.5 * SPACING_3D and c["max"][2] - c["min"][2] > 0.5 * SPACING_3D, c
        # and spread over x and y about the cone axis
        for ax in (0, 1):
            assert c["min"][ax] < -0.03 and c["max"][ax] > 0.03, (ax, c)
    # The cone (0.30 m high at t = 0) slumps: its top falls from frame to frame
    # (at 30 mm spacing it is one or two rows by 0.3 s).
    tops = [c["max"][2] for c in clouds]
    assert clouds[0]["max"][2] - clouds[0]["min"][2] > 0.1, clouds[0]
    assert tops == sorted(tops, reverse=True) and tops[-1] < tops[0] - 0.05, tops
