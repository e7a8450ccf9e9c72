"""Random sequences of fmi2 calls on ConcreteMPS.fmu (issue 6, bad input).

Each sequence runs in its own Python subprocess (this file with `--child`), so a
crash of the FMU (segfault, abort, stack overflow) shows as a non-zero exit or a
signal instead of killing pytest. A sequence mixes calls in and out of order,
values of every kind (NaN, infinities, negative, huge, wrong value references,
unknown scenes), state save / restore / (de)serialisation of mutated bytes, and
two instances interleaved. What every sequence must show:

- the child exits normally (no crash, no hang past its timeout);
- no call returns fmi2Fatal, and no log says "internal error" (a caught panic);
- every refused call (fmi2Discard / fmi2Error) logged at least one message;
- a call the FMI 2.0 state machine forbids in the state the instance is known
  to be in returns fmi2Error with "Illegal call sequence" in the log;
- a non-finite Real, or an unknown value reference, is never accepted;
- the outputs read after a successful step are finite.

Needs target/fmu/ConcreteMPS.fmu (`cargo run --release -p concrete-mps-fmu --bin package-fmu`).
FMU_FUZZ_SEQUENCES (default 36) and FMU_FUZZ_SEED change the amount and the seeds.
"""

import json
import math
import os
import pathlib
import random
import struct
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

# States of the FMI 2.0 Co-Simulation state machine (standard, section 4.2.4).
INST, INIT, DONE, FAILED, TERM, ERROR = "instantiated", "init", "stepComplete", "stepFailed", "terminated", "error"
ALL = {INST, INIT, DONE, FAILED, TERM, ERROR}

# Where each call is allowed (the standard's table; CANCELED is never reached here).
ALLOWED = {
    "setupExperiment": {INST},
    "enterInitializationMode": {INST},
    "exitInitializationMode": {INIT},
    "terminate": {DONE, FAILED},
    "reset": ALL,
    "get": {INIT, DONE, FAILED, TERM, ERROR},
    "set": {INST, INIT, DONE},
    "doStep": {DONE},
    "getFMUstate": {INST, INIT, DONE, FAILED, TERM},
    "setFMUstate": ALL,
    "freeFMUstate": ALL,
    "serialize": ALL,
    "deserialize": ALL,
}

# Value references (fmu/src/model.rs).
REAL_INPUTS = {0: "pour_rate", 1: "yield_stress", 2: "plastic_viscosity", 3: "density", 4: "beta", 5: "particle_spacing"}
REAL_OUTPUTS = {
    8: "flow_distance", 9: "poured_volume", 10: "unyielded_fraction", 11: "front_velocity", 14: "spread_diameter",
    17: "kinetic_energy", 18: "max_speed",
}
VR_SCENE, VR_MCAP, VR_COUNT, VR_STOPPED = 6, 7, 12, 13
INTEGER_OUTPUTS = {VR_COUNT: "particle_count", 15: "escaped_particles", 16: "blocked_at_walls"}
BOOLEAN_OUTPUTS = {VR_STOPPED: "stopped", 19: "inlet_blocked"}
BAD_VRS = [20, 99, 1000, 2**31 - 1, 2**32 - 1]

NASTY_REALS = [
    float("nan"), float("inf"), float("-inf"), -1.0, -0.0, 0.0, 1e308, -1e308, 5e-324, 1e-300, 1e300,
]
GOOD = {
    "pour_rate": [0.0, 1e-3, 2e-3, 5e-3],
    "yield_stress": [0.0, 50.0, 125.0, 1000.0],
    "plastic_viscosity": [1e-3, 10.0, 50.0, 1000.0],
    "density": [1000.0, 2300.0],
    "beta": [1e-4, 0.02, 1.0],
    # coarse spacings only: a fine one makes a legal but slow simulation
    "particle_spacing": [0.03, 0.04, 0.05],
}
SCENES = ["channel-pour", "lflow", "hydrostatic", "dam-break", "slump", "", "no-such-scene",
          "/nonexistent/scene.toml", "../../../../etc/passwd", "x" * 5000, "lflow\n", "\u00e9t\u00e9"]
STEPS = [0.05, 0.1, 0.2, 0.0, -0.1, float("nan"), float("inf"), 1e-6, 1e-300]


def child(unzipdir, seed, length, tmpdir):
    """Run one sequence; print one JSON line with what was seen. Exits 0 unless the FMU crashes."""
    from fmpy import read_model_description
    from fmpy.fmi1 import FMICallException

    from fmu_helpers import Slave

    md = read_model_description(os.path.join(unzipdir, "modelDescription.xml"))
    rng = random.Random(seed)
    # fmpy's native logger proxy is process-wide: with two instances, messages of
    # one may arrive through the other's callback. Keep them in one list, by name.
    messages = []

    class SharedLogSlave(Slave):
        def _log(self, env, instance_name, status, category, message):
            messages.append((instance_name.decode("utf-8", "replace"), status,
                             message.decode("utf-8", "replace")))

    problems = []
    trace = []

    class Inst:
        def __init__(self, name):
            self.name = name
            self.s = SharedLogSlave(unzipdir, md, name=name)
            self.states = {INST}  # the states the instance may be in
            self.time = 0.0  # None: not known
            self.start = 0.0
            self.saved = {}  # id -> (state handle, states, time)
            self.next_id = 0
            self.freed = False

    insts = [Inst(f"fuzz{seed}a")]
    if rng.random() < 0.3:
        insts.append(Inst(f"fuzz{seed}b"))

    def call(inst, fname, fn, *args):
        n0 = len(messages)
        try:
            r = fn(*args)
            status = 0
        except FMICallException as e:
            r, status = None, e.status
        new = [(st, m) for name, st, m in messages[n0:] if name == inst.name]
        trace.append((fname, status))
        texts = [m for _, m in new]
        if status == 4:
            problems.append(f"{fname}{args!r:.200}: fmi2Fatal: {texts}")
        for t in texts:
            if "internal error" in t or "panicked" in t:
                problems.append(f"{fname}: caught panic: {t}")
        if status >= 2 and not new:
            problems.append(f"{fname}{args!r:.200}: status {status} without a logged reason")
        return status, r, texts

    def legality(inst, kind):
        allowed = ALLOWED[kind]
        if inst.states <= allowed:
            return True
        if not (inst.states & allowed):
            return False
        return None  # depends on which state it is in

    counts = {"illegal_checked": 0, "steps_ok": 0, "nonfinite_refused": 0, "restored": 0}

    def expect_illegal(inst, fname, status, texts):
        counts["illegal_checked"] += 1
        if status != 3 or not any("Illegal call sequence" in t for t in texts):
            problems.append(
                f"{fname} in state {sorted(inst.states)}: expected fmi2Error 'Illegal call sequence', "
                f"got status {status}: {texts}"
            )

    def real_value(name):
        r = rng.random()
        if r < 0.55:
            return rng.choice(GOOD[name])
        return rng.choice(NASTY_REALS)

    def outputs_finite(inst, where):
        st, r, _ = call(inst, "getReal", inst.s.fmu.getReal, list(REAL_OUTPUTS))
        if st == 0 and r is not None:
            for vr, v in zip(REAL_OUTPUTS, r):
                if not math.isfinite(v):
                    problems.append(f"{where}: output {REAL_OUTPUTS[vr]} = {v}")

    def op_set_real(inst):
        kind = legality(inst, "set")
        vrs = rng.sample(list(REAL_INPUTS), rng.randint(1, 3))
        if rng.random() < 0.1:
            vrs.append(rng.choice(BAD_VRS + list(REAL_OUTPUTS)))
        vals = [real_value(REAL_INPUTS.get(v, "density")) for v in vrs]
        st, _, texts = call(inst, "setReal", inst.s.fmu.setReal, vrs, vals)
        if kind is False:
            expect_illegal(inst, "setReal", st, texts)
            return
        bad_vr = any(v not in REAL_INPUTS for v in vrs)
        nonfinite = any(not math.isfinite(x) for x in vals)
        if (bad_vr or nonfinite) and st == 0:
            problems.append(f"setReal({vrs}, {vals}) accepted in {sorted(inst.states)}")
        elif nonfinite:
            counts["nonfinite_refused"] += 1

    def op_get(inst):
        kind = legality(inst, "get")
        which = rng.choice(["real", "integer", "boolean", "string"])
        bad = rng.random() < 0.2
        if which == "real":
            vrs = [rng.choice(BAD_VRS)] if bad else rng.sample(list(REAL_INPUTS) + list(REAL_OUTPUTS), 3)
            fn = inst.s.fmu.getReal
        elif which == "integer":
            vrs = [rng.choice(BAD_VRS + [0])] if bad else list(INTEGER_OUTPUTS)
            fn = inst.s.fmu.getInteger
        elif which == "boolean":
            vrs = [rng.choice(BAD_VRS + [0])] if bad else list(BOOLEAN_OUTPUTS)
            fn = inst.s.fmu.getBoolean
        else:
            vrs = [rng.choice(BAD_VRS + [0])] if bad else [VR_SCENE, VR_MCAP]
            fn = inst.s.fmu.getString
        st, r, texts = call(inst, "get" + which, fn, vrs)
        if kind is False:
            expect_illegal(inst, "get" + which, st, texts)
        elif bad and st == 0:
            problems.append(f"get{which}({vrs}) of a wrong value reference accepted")
        elif st == 0 and which == "real" and r is not None:
            for vr, v in zip(vrs, r):
                if vr in REAL_OUTPUTS and not math.isfinite(v):
                    problems.append(f"output {REAL_OUTPUTS[vr]} = {v} in {sorted(inst.states)}")

    def op_set_other(inst):
        kind = legality(inst, "set")
        r = rng.random()
        if r < 0.6:
            vr = VR_SCENE if rng.random() < 0.7 else VR_MCAP
            if vr == VR_SCENE:
                val = rng.choice(SCENES)
            else:
                val = rng.choice(["", os.path.join(tmpdir, f"run{seed}.mcap"), "/nonexistent/dir/x.mcap", "/proc/x.mcap"])
            st, _, texts = call(inst, "setString", inst.s.fmu.setString, [vr], [val])
        elif r < 0.8:
            vr = rng.choice(list(INTEGER_OUTPUTS) + [0] + BAD_VRS)
            st, _, texts = call(inst, "setInteger", inst.s.fmu.setInteger, [vr], [rng.choice([0, -1, 2**31 - 1])])
            if kind is not False and st == 0:
                problems.append(f"setInteger({vr}) accepted (the FMU has no Integer input)")
        else:
            vr = rng.choice(list(BOOLEAN_OUTPUTS) + [0] + BAD_VRS)
            st, _, texts = call(inst, "setBoolean", inst.s.fmu.setBoolean, [vr], [True])
            if kind is not False and st == 0:
                problems.append(f"setBoolean({vr}) accepted (the FMU has no Boolean input)")
        if kind is False:
            expect_illegal(inst, "set", st, texts)

    def op_setup(inst):
        kind = legality(inst, "setupExperiment")
        start = rng.choice([0.0, 0.0, 1.5, -1.0, float("nan"), float("inf"), 1e300])
        stop = rng.choice([None, 10.0, 0.5, -5.0, float("nan")])
        st, _, texts = call(inst, "setupExperiment", inst.s.fmu.setupExperiment, None, start, stop)
        if kind is False:
            expect_illegal(inst, "setupExperiment", st, texts)
        elif st == 0:
            if not math.isfinite(start):
                problems.append(f"setupExperiment(startTime={start}) accepted")
            inst.start = start
            inst.time = start

    def op_enter(inst):
        kind = legality(inst, "enterInitializationMode")
        st, _, texts = call(inst, "enterInitializationMode", inst.s.fmu.enterInitializationMode)
        if kind is False:
            expect_illegal(inst, "enterInitializationMode", st, texts)
        elif st == 0:
            inst.states = {INIT}
        elif kind is None:
            inst.states = inst.states | {INIT}

    def op_exit(inst):
        # keep the simulation small: a coarse spacing before building it, most of the time
        if rng.random() < 0.8 and INIT in inst.states:
            call(inst, "setReal", inst.s.fmu.setReal, [5], [rng.choice(GOOD["particle_spacing"])])
        kind = legality(inst, "exitInitializationMode")
        st, _, texts = call(inst, "exitInitializationMode", inst.s.fmu.exitInitializationMode)
        if kind is False:
            expect_illegal(inst, "exitInitializationMode", st, texts)
        elif st == 0:
            inst.states = {DONE}
            inst.time = inst.start
            outputs_finite(inst, "after exitInitializationMode")
        elif kind is None:
            inst.states = inst.states | {DONE, ERROR}
        else:
            inst.states = {INIT, ERROR}

    def op_step(inst):
        kind = legality(inst, "doStep")
        h = rng.choice(STEPS)
        if inst.time is None or rng.random() < 0.15:
            cur = rng.choice([0.0, 1.0, -1.0, float("nan"), 1e9])
        else:
            cur = inst.time
        st, _, texts = call(inst, "doStep", inst.s.fmu.doStep, cur, h)
        if kind is False:
            expect_illegal(inst, "doStep", st, texts)
            return
        if st == 0:
            if not (math.isfinite(h) and h > 0 and math.isfinite(cur)):
                problems.append(f"doStep({cur}, {h}) accepted")
            inst.states = {DONE}
            inst.time = cur + h
            counts["steps_ok"] += 1
            outputs_finite(inst, f"after doStep({cur}, {h})")
        elif st == 2:
            inst.states = {FAILED}
            inst.time = None
        else:
            inst.states = inst.states | {ERROR}

    def op_terminate(inst):
        kind = legality(inst, "terminate")
        st, _, texts = call(inst, "terminate", inst.s.fmu.terminate)
        if kind is False:
            expect_illegal(inst, "terminate", st, texts)
        else:
            inst.states = {TERM} if st == 0 else inst.states | {TERM, ERROR}

    def op_reset(inst):
        st, _, _ = call(inst, "reset", inst.s.fmu.reset)
        if st == 0:
            inst.states = {INST}
            inst.time = 0.0
            inst.start = 0.0
        else:
            inst.states = ALL
            inst.time = None

    def op_get_state(inst):
        kind = legality(inst, "getFMUstate")
        st, handle, texts = call(inst, "getFMUstate", inst.s.fmu.getFMUstate)
        if kind is False:
            expect_illegal(inst, "getFMUstate", st, texts)
        elif st == 0:
            inst.saved[inst.next_id] = (handle, set(inst.states), inst.time, inst.start)
            inst.next_id += 1

    def op_set_state(inst):
        if not inst.saved:
            return
        k = rng.choice(list(inst.saved))
        handle, states, time, start = inst.saved[k]
        st, _, _ = call(inst, "setFMUstate", inst.s.fmu.setFMUstate, handle)
        if st == 0:
            counts["restored"] += 1
            inst.states = set(states)
            inst.time = time
            inst.start = start

    def op_free_state(inst):
        if not inst.saved:
            return
        k = rng.choice(list(inst.saved))
        handle = inst.saved.pop(k)[0]
        call(inst, "freeFMUstate", inst.s.fmu.freeFMUstate, handle)

    def op_serialize(inst):
        if not inst.saved:
            return
        k = rng.choice(list(inst.saved))
        handle, states, time, start = inst.saved[k]
        st, data, _ = call(inst, "serializeFMUstate", inst.s.fmu.serializeFMUstate, handle)
        if st != 0 or data is None:
            return
        data = bytearray(data)
        m = rng.random()
        mutated = True
        if m < 0.25:
            mutated = False
        elif m < 0.45:
            data = data[: rng.randrange(len(data) + 1)]
        elif m < 0.75:
            for _ in range(rng.randint(1, 8)):
                i = rng.randrange(len(data))
                data[i] = rng.randrange(256)
        elif m < 0.9:
            # NaN into a float somewhere in the payload (positions, velocities, time)
            i = rng.randrange(24, max(25, len(data) - 8))
            data[i : i + 8] = struct.pack("<d", float("nan"))
        else:
            data = bytearray(rng.randrange(256) for _ in range(rng.randint(0, 64)))
        st, new, _ = call(inst, "deSerializeFMUstate", inst.s.fmu.deSerializeFMUstate, bytes(data))
        if st == 0 and new is not None:
            inst.saved[inst.next_id] = (new, set(states) if not mutated else ALL, time if not mutated else None,
                                        start if not mutated else 0.0)
            inst.next_id += 1

    ops = [
        (op_set_real, 14), (op_get, 12), (op_set_other, 6), (op_setup, 4), (op_enter, 6), (op_exit, 7),
        (op_step, 24), (op_terminate, 2), (op_reset, 2), (op_get_state, 4), (op_set_state, 4),
        (op_free_state, 2), (op_serialize, 4),
    ]
    funcs = [f for f, _ in ops]
    weights = [w for _, w in ops]
    # Half the sequences start with a legal set-up, so the random calls reach the
    # stepping states; the others start anywhere.
    if rng.random() < 0.5:
        inst = insts[0]
        op_setup_legal = inst.s.fmu.setupExperiment
        call(inst, "setupExperiment", op_setup_legal, None, 0.0, None)
        call(inst, "enterInitializationMode", inst.s.fmu.enterInitializationMode)
        call(inst, "setReal", inst.s.fmu.setReal, [5], [0.04])
        st, _, texts = call(inst, "exitInitializationMode", inst.s.fmu.exitInitializationMode)
        if st != 0:
            problems.append(f"legal initialisation failed: {texts}")
        inst.states = {DONE}
    for _ in range(length):
        inst = rng.choice(insts)
        f = rng.choices(funcs, weights)[0]
        f(inst)
    # A freed instance: calls on it return fmi2Error, without a crash.
    inst = insts[0]
    if rng.random() < 0.3:
        inst.s.fmu.fmi2FreeInstance(inst.s.fmu.component)
        inst.freed = True
        try:
            st = inst.s.fmu.fmi2DoStep(inst.s.fmu.component, 0.0, 0.1, 1)
        except FMICallException as e:
            st = e.status
        if st != 3:
            problems.append(f"doStep on a freed instance returned {st}")
    for i in insts:
        if not i.freed:
            i.s.free()
    print(json.dumps({"seed": seed, "calls": len(trace), "problems": problems,
                      "statuses": sorted({s for _, s in trace}), "counts": counts}))
    sys.stdout.flush()


# ------------------------------------------------------------------ pytest side

import pytest  # noqa: E402


@pytest.fixture(scope="module")
def unzipdir(tmp_path_factory):
    from fmpy import extract

    from fmu_helpers import fmu_path

    p = fmu_path()
    if not p.is_file():
        pytest.fail(f"{p} missing: run `cargo run --release -p concrete-mps-fmu --bin package-fmu`")
    return extract(str(p), unzipdir=str(tmp_path_factory.mktemp("fuzz") / "ConcreteMPS"))


def test_value_reference_table_matches_the_model_description(unzipdir):
    """The tables above drive the fuzzer: a variable added to the FMU must be added here."""
    from fmpy import read_model_description

    md = read_model_description(os.path.join(unzipdir, "modelDescription.xml"))
    by_vr = {v.valueReference: v.name for v in md.modelVariables}
    expected = {**REAL_INPUTS, **REAL_OUTPUTS, **INTEGER_OUTPUTS, **BOOLEAN_OUTPUTS, VR_SCENE: "scene",
                VR_MCAP: "mcap_path"}
    assert by_vr == expected
    assert not set(BAD_VRS) & set(by_vr)


def run_child(unzipdir, seed, length, tmpdir, timeout=60, mem_bytes=None):
    def limits():
        if mem_bytes:
            import resource

            resource.setrlimit(resource.RLIMIT_AS, (mem_bytes, mem_bytes))

    env = dict(os.environ, RAYON_NUM_THREADS="1")
    return subprocess.run(
        [sys.executable, __file__, "--child", unzipdir, str(seed), str(length), str(tmpdir)],
        capture_output=True, text=True, timeout=timeout, env=env, preexec_fn=limits,
    )


def test_random_fmi2_call_sequences(unzipdir, tmp_path):
    n = int(os.environ.get("FMU_FUZZ_SEQUENCES", "36"))
    base = int(os.environ.get("FMU_FUZZ_SEED", "6000"))
    seeds = [base + k for k in range(n)]
    counts = []

    def one(seed):
        length = 25 + seed % 30
        try:
            r = run_child(unzipdir, seed, length, tmp_path)
        except subprocess.TimeoutExpired:
            return seed, "timeout", [f"sequence {seed} (length {length}) ran past 60 s"], set()
        if r.returncode != 0:
            how = f"signal {-r.returncode}" if r.returncode < 0 else f"exit {r.returncode}"
            return seed, "crash", [f"child {how}: {r.stderr[-2000:]}"], set()
        line = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else "{}"
        out = json.loads(line)
        counts.append(out.get("counts", {}))
        return seed, "ok", out.get("problems", []), set(out.get("statuses", []))

    with ThreadPoolExecutor(max_workers=2) as ex:
        results = list(ex.map(one, seeds))
    failures = [(s, kind, p) for s, kind, p, _ in results if p]
    seen = set().union(*(st for *_, st in results))
    # the sequences reached both accepted and refused calls, stepped, and hit the
    # state machine's refusals and the non-finite checks
    assert 0 in seen and 3 in seen, seen
    total = {k: sum(c.get(k, 0) for c in counts) for k in ("illegal_checked", "steps_ok", "nonfinite_refused", "restored")}
    print("fuzz totals:", total)
    if not failures:
        assert total["steps_ok"] >= n // 2 and total["illegal_checked"] >= n, total
        assert total["nonfinite_refused"] >= 1 and total["restored"] >= 1, total
    assert not failures, "\n".join(f"seed {s} ({kind}): {p[:5]}" for s, kind, p in failures[:10])


def test_scene_path_to_an_endless_file_is_refused(unzipdir, tmp_path):
    """The master sets `scene` to a device that never ends: the FMU must refuse it
    (fmi2Error, logged) instead of reading it into memory. Run under a 3 GiB
    address-space limit so the failure is an abort, not a full machine."""
    code = (
        "import sys; sys.path.insert(0, %r)\n"
        "from fmpy import read_model_description\n"
        "from fmpy.fmi1 import FMICallException\n"
        "from fmu_helpers import Slave\n"
        "import os\n"
        "d = %r\n"
        "s = Slave(d, read_model_description(os.path.join(d, 'modelDescription.xml')))\n"
        "s.fmu.setupExperiment(startTime=0.0)\n"
        "s.fmu.enterInitializationMode()\n"
        "import resource, time\n"
        "t0 = time.time()\n"
        "try:\n"
        "    s.fmu.setString([6], ['/dev/zero'])\n"
        "    s.fmu.exitInitializationMode(); print('ACCEPTED')\n"
        "except FMICallException as e:\n"
        "    print('REFUSED', e.status, repr(s.last_error()[:200]))\n"
        "print('SECONDS', time.time() - t0)\n"
        "print('MAXRSS_MB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024)\n"
    ) % (str(HERE), str(unzipdir))

    def limits():
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))

    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30,
                           preexec_fn=limits)
    except subprocess.TimeoutExpired:
        pytest.fail("exitInitializationMode with scene = /dev/zero still running after 30 s")
    assert r.returncode == 0, f"FMU process died (exit {r.returncode}): {r.stderr[-500:]}"
    assert "REFUSED 3" in r.stdout, r.stdout
    rss = int(r.stdout.split("MAXRSS_MB")[1].split()[0])
    secs = float(r.stdout.split("SECONDS")[1].split()[0])
    # refused after a bounded read, not after filling the 3 GiB the child may use
    assert rss < 512 and secs < 2.0, r.stdout


if __name__ == "__main__" and len(sys.argv) >= 6 and sys.argv[1] == "--child":
    child(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5])
