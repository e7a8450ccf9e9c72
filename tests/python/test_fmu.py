"""FMI 2.0 Co-Simulation FMU of concrete-mps (issue 3), driven through fmpy.

Needs target/fmu/ConcreteMPS.fmu: `cargo run --release -p concrete-mps-fmu --bin package-fmu`.
Coarse particle spacing and a few simulated seconds keep the file fast.
"""

import ctypes
import math
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

import fmpy
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import fmi2LastSuccessfulTime
from fmpy.validation import validate_fmu

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
from fmu_helpers import COARSE_SPACING, Slave, fmu_path, integral_of_recorded_rate  # noqa: E402

RATE = 2.0e-3  # m3/s, the default scene's pour rate
# the hard case of a pour into a small closed formwork until the nozzle is covered
POUR_UNTIL_FULL = pathlib.Path(__file__).resolve().parents[2] / "examples" / "scenes" / "hard" / "pour-until-full.toml"

INPUTS = {"pour_rate": "m3/s", "yield_stress": "Pa", "plastic_viscosity": "Pa.s"}
PARAMETERS = {"density", "scene", "particle_spacing", "beta", "mcap_path"}
OUTPUTS = {"flow_distance", "poured_volume", "unyielded_fraction", "front_velocity", "particle_count", "stopped",
           "spread_diameter", "escaped_particles", "blocked_at_walls", "kinetic_energy", "max_speed", "inlet_blocked"}


@pytest.fixture(scope="session")
def fmu_file():
    p = fmu_path()
    if not p.is_file():
        pytest.fail(f"{p} missing: run `cargo run --release -p concrete-mps-fmu --bin package-fmu`")
    return str(p)


@pytest.fixture(scope="session")
def fmu_md(fmu_file):
    return read_model_description(fmu_file)


@pytest.fixture(scope="session")
def fmu_unzipdir(fmu_file, tmp_path_factory):
    d = tmp_path_factory.mktemp("fmu")
    return extract(fmu_file, unzipdir=str(d / "ConcreteMPS"))


@pytest.fixture
def fmu_slave(fmu_unzipdir, fmu_md):
    """A fresh instance (freed after the test)."""
    slaves = []

    def make(name="instance", **kw):
        s = Slave(fmu_unzipdir, fmu_md, name=name, **kw)
        slaves.append(s)
        return s

    yield make
    for s in slaves:
        s.free()


def coarse(**values):
    v = {"particle_spacing": COARSE_SPACING}
    v.update(values)
    return v


# ---------------------------------------------------------------- description


def test_validate_fmu_reports_no_problem(fmu_file):
    assert validate_fmu(fmu_file) == []


def test_material_variables_declare_the_solver_ranges(fmu_md):
    # fmpy reads min/max, so an importer can show and clamp them; the start lies inside
    v = {x.name: x for x in fmu_md.modelVariables}
    for name, lo, hi in (("yield_stress", 0.0, 1e6), ("plastic_viscosity", 1e-6, 1e9),
                         ("density", 1e-2, 1e5), ("beta", 1e-9, 1.0)):
        assert (float(v[name].min), float(v[name].max)) == (lo, hi), name
        assert lo <= float(v[name].start) <= hi, name
    assert v["pour_rate"].min is None and v["pour_rate"].max is None


def test_model_description_lists_the_variables(fmu_md, fmu_file, capsys):
    v = {x.name: x for x in fmu_md.modelVariables}
    assert set(v) == set(INPUTS) | PARAMETERS | OUTPUTS
    for name, unit in INPUTS.items():
        assert v[name].causality == "input" and v[name].unit == unit and v[name].start is not None
    for name in PARAMETERS:
        assert v[name].causality == "parameter" and v[name].start is not None
    for name in OUTPUTS:
        assert v[name].causality == "output"
    assert v["scene"].type == "String" and v["scene"].start == "channel-pour"
    assert v["particle_count"].type == "Integer" and v["stopped"].type == "Boolean"
    assert v["escaped_particles"].type == "Integer" and v["blocked_at_walls"].type == "Integer"
    assert v["inlet_blocked"].type == "Boolean"
    assert v["kinetic_energy"].unit == "J" and v["max_speed"].unit == "m/s"
    assert v["flow_distance"].unit == "m" and v["poured_volume"].unit == "m3"
    units = {u.name for u in fmu_md.unitDefinitions}
    assert {"m", "m3", "m3/s", "m/s", "Pa", "Pa.s", "kg/m3", "J"} <= units
    outputs = {u.variable.name for u in fmu_md.outputs}
    initial = {u.variable.name for u in fmu_md.initialUnknowns}
    assert outputs == OUTPUTS and initial == OUTPUTS
    cs = fmu_md.coSimulation
    assert cs.modelIdentifier == "ConcreteMPS"
    assert cs.canHandleVariableCommunicationStepSize
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    # `fmpy info` lists the variables
    fmpy.dump(fmu_file)
    text = capsys.readouterr().out
    for name in set(INPUTS) | OUTPUTS:
        assert name in text


def test_fmpy_info_command_line(fmu_file):
    """`fmpy info ConcreteMPS.fmu` (the command line entry point, run as `python -m fmpy`)."""
    out = subprocess.run([sys.executable, "-m", "fmpy", "info", fmu_file],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    for name in set(INPUTS) | OUTPUTS:
        assert name in out.stdout, out.stdout


def test_archive_layout(fmu_unzipdir):
    import pathlib

    d = pathlib.Path(fmu_unzipdir)
    assert (d / "modelDescription.xml").is_file()
    assert (d / "binaries" / "linux64" / "ConcreteMPS.so").is_file()
    for scene in ["lflow", "dam-break", "hydrostatic", "slump", "channel-pour"]:
        assert (d / "resources" / f"{scene}.toml").is_file()
    assert any(p.name.lower().startswith("readme") for p in (d / "resources").iterdir())


# ---------------------------------------------------------------- simulate_fmu


def pour_schedule():
    """Pour on (0-1.5 s), pause (1.5-3 s), pour again (3-4.5 s)."""
    return np.array(
        [(0.0, RATE), (1.5, RATE), (1.5, 0.0), (3.0, 0.0), (3.0, RATE), (4.5, RATE)],
        dtype=[("time", np.float64), ("pour_rate", np.float64)],
    )


def test_pour_on_pause_pour_again(fmu_file):
    r = simulate_fmu(
        fmu_file,
        stop_time=4.5,
        output_interval=0.05,
        start_values=coarse(),
        input=pour_schedule(),
        output=["flow_distance", "poured_volume", "pour_rate", "particle_count"],
    )
    t, d, vol, q = r["time"], r["flow_distance"], r["poured_volume"], r["pour_rate"]
    # flow distance never decreases
    assert np.all(np.diff(d) >= 0.0), d
    # it grows while pouring
    def at(time):
        return int(np.argmin(np.abs(t - time)))
    assert d[at(1.5)] > d[at(0.0)]
    assert d[at(4.5)] > d[at(3.0)], (d[at(3.0)], d[at(4.5)])
    # the FMU saw the schedule: on, off, on
    assert q[at(1.0)] == RATE and q[at(2.0)] == 0.0 and q[at(4.0)] == RATE
    # poured volume = integral of the pour rate (the analytic 2 x 1.5 s x RATE, and the recorded one)
    expected = RATE * 3.0
    assert math.isclose(integral_of_recorded_rate(r), expected, rel_tol=1e-9)
    assert math.isclose(vol[-1], expected, rel_tol=0.01), (vol[-1], expected)
    # nothing is poured during the pause
    assert math.isclose(vol[at(3.0)], vol[at(1.5)], rel_tol=1e-6)
    assert math.isclose(vol[at(1.5)], RATE * 1.5, rel_tol=0.01)


def test_a_full_formwork_blocks_the_inlet_and_the_importer_sees_it(fmu_file):
    # the hard case `pour-until-full`: 0.15 m x 0.15 m x 0.2 m of formwork under a
    # nozzle pouring 0.02 m3/s, so it is full after about 0.2 s of the 1.5 s run
    scene = POUR_UNTIL_FULL
    r = simulate_fmu(
        fmu_file,
        stop_time=1.5,
        output_interval=0.05,
        start_values=coarse(scene=str(scene), pour_rate=0.02),
        output=["poured_volume", "inlet_blocked", "kinetic_energy", "max_speed", "particle_count"],
    )
    t, vol, blocked = r["time"], r["poured_volume"], r["inlet_blocked"]
    ke, vmax = r["kinetic_energy"], r["max_speed"]
    assert not blocked[0] and vol[1] > 0.0
    assert blocked[-10:].all(), blocked
    first = int(np.argmax(blocked))
    assert 0.1 <= t[first] <= 0.5, t[first]
    # while blocked the pour waits: of the 0.02 m3/s asked, (almost) nothing goes in
    asked = 0.02 * (t[-1] - t[first])
    assert vol[-1] - vol[first] < 0.05 * asked, (vol[first], vol[-1], asked)
    # the formwork holds what was poured: 0.15 x 0.15 x 0.2 m = 4.5e-3 m3 (+ one row at the nozzle)
    assert 0.7 * 4.5e-3 < vol[-1] < 1.3 * 4.5e-3, vol[-1]
    # no particle is faster than the fastest: KE <= M vmax^2 / 2 (M: the particles' mass)
    assert np.all(np.isfinite(ke)) and np.all(ke >= 0.0) and np.all(vmax >= 0.0)
    mass = 2300.0 * r["particle_count"] * COARSE_SPACING**2 * 0.2
    assert np.all(ke <= 0.5 * mass * vmax**2 * (1 + 1e-9))
    assert ke[first - 1] > 0.0 and vmax[first - 1] > 0.0


def test_the_importer_is_warned_when_the_formwork_fills(fmu_slave):
    scene = POUR_UNTIL_FULL
    s = fmu_slave()
    s.init(scene=str(scene), particle_spacing=COARSE_SPACING, pour_rate=0.02)
    s.advance(1.0, 0.05)
    assert s.fmu.getBoolean([s.vr["inlet_blocked"]]) == [True]
    warnings = [m for st, m in s.messages if st == 1]  # fmi2Warning
    full = [m for m in warnings if "the formwork is full at the nozzle" in m]
    # once on blocking (a settling fill may free a row and block again), not at every step
    assert 1 <= len(full) <= 3, warnings
    assert "poured_volume is" in full[0] and "m3" in full[0], full[0]


def test_higher_yield_stress_flows_less_far(fmu_file):
    def flow(yield_stress):
        r = simulate_fmu(fmu_file, stop_time=3.0, output_interval=0.1,
                         start_values=coarse(yield_stress=yield_stress), output=["flow_distance"])
        return r["flow_distance"][-1]

    low, high = flow(20.0), flow(400.0)
    assert high < low, (low, high)


def test_rheology_change_between_steps_takes_effect(fmu_slave):
    a, b = fmu_slave("a"), fmu_slave("b")
    a.init(**coarse(yield_stress=20.0))
    b.init(**coarse(yield_stress=20.0))
    a.advance(1.0, 0.1)
    b.advance(1.0, 0.1)
    assert a.outputs() == b.outputs()
    b.set(yield_stress=400.0, plastic_viscosity=80.0)  # the concrete stiffens
    assert b.get("yield_stress") == 400.0
    a.advance(3.0, 0.1)
    b.advance(3.0, 0.1)
    assert b.get("flow_distance") < a.get("flow_distance")


# ---------------------------------------------------------------- FMU state


def test_get_set_state_round_trip(fmu_slave):
    s = fmu_slave()
    s.init(**coarse())
    s.advance(1.0, 0.1)
    state = s.fmu.getFMUstate()
    t1 = s.time  # the master's own clock (1.0 up to rounding)
    s.advance(2.0, 0.1)
    first = s.outputs()
    s.fmu.setFMUstate(state)
    s.time = t1
    assert s.fmu.getRealStatus(fmi2LastSuccessfulTime) == t1
    s.advance(2.0, 0.1)
    assert s.outputs() == first
    s.fmu.freeFMUstate(state)


def test_serialize_free_deserialize_into_fresh_instance(fmu_slave, fmu_unzipdir, fmu_md):
    s = fmu_slave("first")
    s.init(**coarse(yield_stress=80.0))
    s.advance(1.0, 0.1)
    state = s.fmu.getFMUstate()
    t1 = s.time
    blob = s.fmu.serializeFMUstate(state)
    s.fmu.freeFMUstate(state)
    s.advance(2.0, 0.1)
    expected = s.outputs()
    s.free()

    fresh = Slave(fmu_unzipdir, fmu_md, name="fresh")
    try:
        # a fresh instance, still at its start values (different from the saved ones)
        st = fresh.fmu.deSerializeFMUstate(blob)
        fresh.fmu.setFMUstate(st)
        fresh.fmu.freeFMUstate(st)
        assert fresh.get("yield_stress") == 80.0
        fresh.time = t1
        fresh.advance(2.0, 0.1)
        assert fresh.outputs() == expected
    finally:
        fresh.free()
    # fmu_slave's teardown would free `s` again: drop it from its list
    s.free = lambda: None


def test_two_instances_in_one_process_are_independent(fmu_slave):
    def alone(ys, visc):
        x = fmu_slave(f"alone-{ys}")
        x.init(**coarse(yield_stress=ys, plastic_viscosity=visc))
        x.advance(2.0, 0.1)
        return x.outputs()

    ref_a, ref_b = alone(30.0, 40.0), alone(300.0, 90.0)
    a, b = fmu_slave("a"), fmu_slave("b")
    a.init(**coarse(yield_stress=30.0, plastic_viscosity=40.0))
    b.init(**coarse(yield_stress=300.0, plastic_viscosity=90.0))
    for _ in range(20):  # interleaved
        a.step(0.1)
        b.step(0.1)
    assert a.outputs() == ref_a
    assert b.outputs() == ref_b
    assert ref_a != ref_b


def test_reset_returns_to_instantiated(fmu_slave):
    s = fmu_slave()
    s.init(**coarse(yield_stress=60.0))
    s.advance(1.0, 0.1)
    first = s.outputs()
    s.fmu.reset()
    assert s.fmu.getReal  # still usable
    s.init(**coarse(yield_stress=60.0))
    s.advance(1.0, 0.1)
    assert s.outputs() == first


# ---------------------------------------------------------------- step sizes


def test_nonzero_start_time(fmu_slave):
    s = fmu_slave()
    s.init(start=100.0, **coarse())
    s.advance(101.0, 0.1)
    assert s.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(101.0)
    assert math.isclose(s.get("poured_volume"), 1.0 * RATE, rel_tol=0.01)


def test_huge_and_tiny_communication_steps(fmu_slave):
    big = fmu_slave("big")
    big.init(**coarse())
    big.step(5.0)
    assert big.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(5.0)
    assert math.isclose(big.get("poured_volume"), 5.0 * RATE, rel_tol=0.01)
    assert big.get("flow_distance") > 0.0

    tiny = fmu_slave("tiny")
    tiny.init(**coarse())
    for _ in range(200):
        tiny.step(1e-4)
    assert tiny.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(0.02)
    assert math.isclose(tiny.get("poured_volume"), 0.02 * RATE, rel_tol=0.01)
    # and the tiny-step instance continues with big steps
    tiny.step(0.98)
    assert math.isclose(tiny.get("poured_volume"), 1.0 * RATE, rel_tol=0.01)


# ---------------------------------------------------------------- bad input


def expect_error(slave, fn, *names):
    with pytest.raises(Exception):
        fn()
    msg = slave.last_error()
    for n in names:
        assert n in msg, msg
    return msg


@pytest.mark.parametrize(
    "name,value",
    [
        ("pour_rate", -1e-3),
        ("pour_rate", float("nan")),
        ("yield_stress", float("nan")),
        ("yield_stress", -5.0),
        ("plastic_viscosity", -1.0),
        ("plastic_viscosity", 0.0),
        ("plastic_viscosity", float("inf")),
        ("density", 0.0),
        ("density", 1e300),  # finite but past the solver's range: lost particles through walls
        ("plastic_viscosity", 1e300),
        ("beta", 2.0),
        ("particle_spacing", -0.01),
    ],
)
def test_bad_values_are_refused_and_the_instance_goes_on(fmu_slave, name, value):
    s = fmu_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set(**coarse())
    before = s.fmu.getReal([s.vr[name]])[0]
    expect_error(s, lambda: s.set(**{name: value}), name)
    assert s.fmu.getReal([s.vr[name]])[0] == before
    s.fmu.exitInitializationMode()
    s.advance(0.2, 0.1)
    if name in ("pour_rate", "yield_stress", "plastic_viscosity", "density", "beta"):
        # the same value is refused at a communication point too, and the run continues
        out = s.outputs()
        expect_error(s, lambda: s.set(**{name: value}), name)
        assert s.outputs() == out
        s.advance(0.4, 0.1)


def test_unknown_scene_is_refused(fmu_slave):
    s = fmu_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    expect_error(s, lambda: s.set(scene="no-such-scene"), "scene", "no-such-scene")
    assert s.fmu.getString([s.vr["scene"]])[0] == b"channel-pour"
    s.set(**coarse())
    s.fmu.exitInitializationMode()
    s.step(0.1)


def test_scene_without_inlet_needs_zero_pour_rate(fmu_slave):
    s = fmu_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set(scene="dam-break", particle_spacing=0.03)
    expect_error(s, s.fmu.exitInitializationMode, "pour_rate", "inlet")
    # still in initialization mode: correct and retry
    s.set(pour_rate=0.0)
    s.fmu.exitInitializationMode()
    s.step(0.05)
    expect_error(s, lambda: s.set(pour_rate=1e-3), "pour_rate", "inlet")


def test_pour_rate_past_the_nozzles_limit_is_refused(fmu_slave):
    # channel-pour's 6 cm nozzle (0.2 m wide): at most 10 m/s, 0.12 m3/s; 1 m3/s (83 m/s)
    # used to push particles through the walls
    s = fmu_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set(**coarse(pour_rate=1.0))
    msg = expect_error(s, s.fmu.exitInitializationMode, "pour_rate", "at most 0.12 m3/s")
    assert "10 m/s" in msg, msg
    s.set(pour_rate=0.12)  # the limit itself is accepted
    s.fmu.exitInitializationMode()
    s.step(0.05)
    out = s.outputs()
    expect_error(s, lambda: s.set(pour_rate=0.5), "pour_rate", "at most")
    assert s.outputs() == out
    s.set(pour_rate=2e-3)
    s.step(0.05)


@pytest.mark.parametrize(
    "spacing,field",
    [
        (1e-300, "particle_spacing"),
        (1e300, "inlet.width"),
        # channel-pour's end wall (0.1 m) is one lattice layer at 0.055 m: it would hold no pressure
        (0.055, "walls[2]"),
    ],
)
def test_bad_spacing_names_the_cause_in_a_short_message(fmu_slave, spacing, field):
    # the size check comes first (no allocation, no saturated nozzle), numbers print short
    s = fmu_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set(particle_spacing=spacing)
    msg = expect_error(s, s.fmu.exitInitializationMode, field, repr(spacing).replace("+", ""))
    assert len(msg) < 400, msg
    s.set(**coarse())
    s.fmu.exitInitializationMode()
    s.step(0.05)


def test_fixed_parameters_and_outputs_cannot_be_set_while_stepping(fmu_slave):
    s = fmu_slave()
    s.init(**coarse())
    expect_error(s, lambda: s.set(particle_spacing=0.02), "particle_spacing")
    expect_error(s, lambda: s.set(scene="lflow"), "scene")
    expect_error(s, lambda: s.fmu.setReal([s.vr["flow_distance"]], [1.0]), "flow_distance")
    expect_error(s, lambda: s.fmu.setReal([999], [1.0]), "999")
    expect_error(s, lambda: s.fmu.setReal([s.vr["particle_count"]], [1.0]), "particle_count")
    s.step(0.1)


def test_illegal_call_sequences(fmu_slave):
    s = fmu_slave()
    expect_error(s, lambda: s.fmu.doStep(0.0, 0.1), "Illegal call sequence")
    expect_error(s, lambda: s.fmu.getReal([s.vr["flow_distance"]]), "Illegal call sequence")
    expect_error(s, s.fmu.exitInitializationMode, "Illegal call sequence")
    s.init(**coarse())
    expect_error(s, s.fmu.enterInitializationMode, "Illegal call sequence")
    expect_error(s, lambda: s.fmu.doStep(0.5, 0.1), "currentCommunicationPoint")
    expect_error(s, lambda: s.fmu.doStep(0.0, -0.1), "communicationStepSize")
    expect_error(s, lambda: s.fmu.doStep(0.0, float("nan")), "communicationStepSize")
    s.step(0.1)
    s.fmu.terminate()
    expect_error(s, lambda: s.fmu.doStep(0.1, 0.1), "Illegal call sequence")
    assert s.get("flow_distance") >= 0.0  # outputs readable after terminate


def test_unsupported_functions_log_why(fmu_slave):
    s = fmu_slave()
    s.init(**coarse())
    expect_error(s, lambda: s.fmu.getDirectionalDerivative([s.vr["flow_distance"]], [s.vr["pour_rate"]], [1.0]),
                 "not supported")
    expect_error(s, lambda: s.fmu.setRealInputDerivatives([s.vr["pour_rate"]], [1], [0.0]), "not supported")
    expect_error(s, lambda: s.fmu.getRealOutputDerivatives([s.vr["flow_distance"]], [1]), "not supported")
    expect_error(s, s.fmu.cancelStep, "no step is pending")
    s.step(0.1)


def test_wrong_guid_is_refused(fmu_unzipdir, fmu_md):
    with pytest.raises(Exception):
        Slave(fmu_unzipdir, fmu_md, guid="{00000000-0000-0000-0000-000000000000}")


def test_bad_serialized_states_are_refused(fmu_slave):
    s = fmu_slave()
    s.init(**coarse())
    expect_error(s, lambda: s.fmu.deSerializeFMUstate(b"garbage" * 10), "header")
    # a real state, truncated and with a corrupt tail
    state = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(state)
    s.fmu.freeFMUstate(state)
    expect_error(s, lambda: s.fmu.deSerializeFMUstate(blob[:-10]), "size")
    # a huge declared size with a small buffer: refused before any read or allocation
    f = s.fmu.fmi2DeSerializeFMUstate
    buf = ctypes.create_string_buffer(blob[:64], 64)
    st = ctypes.c_void_p()
    status = s.fmu.dll.fmi2DeSerializeFMUstate(s.fmu.component, buf, ctypes.c_size_t(2**62), ctypes.byref(st))
    assert status == 3 and "exceeds" in s.last_error()
    assert f is not None
    # a corrupt payload passes the header check but is refused at set, instance unchanged
    bad = bytearray(blob)
    for k in range(60, len(bad), 7):
        bad[k] ^= 0xFF
    out = s.outputs()
    st = s.fmu.deSerializeFMUstate(bytes(bad))
    with pytest.raises(Exception):
        s.fmu.setFMUstate(st)
    s.fmu.freeFMUstate(st)
    assert s.outputs() == out
    s.step(0.1)


def test_resource_location_with_escapes(fmu_file, fmu_md, tmp_path):
    """A scene file found through the resource location, in a folder whose
    name needs percent-escapes in the file URI."""
    d = tmp_path / "with space %25 and ü"
    unzipdir = extract(fmu_file, unzipdir=str(d))
    shutil.copy(f"{unzipdir}/resources/channel-pour.toml", f"{unzipdir}/resources/my scene.toml")
    s = Slave(unzipdir, fmu_md)
    try:
        s.init(scene="my scene.toml", particle_spacing=COARSE_SPACING)
        s.step(0.2)
        assert s.get("poured_volume") > 0.0
    finally:
        s.free()


def test_mcap_path_is_checked(fmu_slave, tmp_path):
    s = fmu_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set(**coarse(mcap_path=str(tmp_path / "no-such-dir" / "run.mcap")))
    expect_error(s, s.fmu.exitInitializationMode, "mcap_path")
    s.set(mcap_path=str(tmp_path / "run.mcap"))
    s.fmu.exitInitializationMode()
    s.step(0.1)
    for _ in range(12):
        s.step(0.05)  # one frame per communication step, at most every 0.05 s
    s.fmu.terminate()
    s.free()
    # The run is recorded as the node records it: ros2 profile, the four topics,
    # every message decodes, log times increase (frames every 0.05 s).
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(tmp_path / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        counts = {}
        last = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert message.log_time >= last.get(channel.topic, 0)
            last[channel.topic] = message.log_time
    assert counts.get("/concrete/walls") == 1
    assert counts.get("/concrete/particles", 0) >= 10
    assert counts["/concrete/particles"] == counts["/concrete/flow_distance"] == counts["/clock"]
    assert counts["/concrete/inlet_blocked"] == counts["/clock"]


def test_escaped_particles_and_particle_count_add_up_to_what_was_placed(fmu_slave, tmp_path):
    # the built-in dam break with its far wall cut to 5 cm: the water runs over
    # it, off the end of the floor and out of the domain
    scene = (pathlib.Path(__file__).resolve().parents[2] / "examples" / "scenes" / "dam-break.toml").read_text()
    cut = scene.replace("min = [0.584, -0.1]\nmax = [0.684, 0.5]", "min = [0.584, -0.1]\nmax = [0.684, 0.05]")
    assert cut != scene
    path = tmp_path / "dam-break-low-wall.toml"
    path.write_text(cut)
    s = fmu_slave()
    s.init(scene=str(path), particle_spacing=0.0146, pour_rate=0.0, yield_stress=0.0, plastic_viscosity=1e-3,
           density=1000.0)
    count, escaped, blocked = (s.vr[n] for n in ("particle_count", "escaped_particles", "blocked_at_walls"))
    n0, e0, b0 = s.fmu.getInteger([count, escaped, blocked])
    assert n0 == 200 and e0 == 0 and b0 == 0
    s.advance(1.5, 0.1)
    n, e = s.fmu.getInteger([count, escaped])
    assert e > 0, "nothing left over the low wall"
    assert n + e == n0, (n, e, n0)
