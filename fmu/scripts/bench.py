#!/usr/bin/env python3
"""Speed of the ConcreteMPS FMU through fmpy (issue 3's benchmark).

    python3 fmu/scripts/bench.py [--stop-time 5] [--spacings 0 0.02 0.03]

1. Real-time factor (simulated s per wall s) of the default scene (channel-pour)
   through fmpy.simulate_fmu, at the scene's own spacing (0 = 0.01 m) and coarser.
2. Per-call cost of fmi2DoStep with a tiny step (1e-4 s, below the solver's own
   step, so each call is one shortened solver step) and, for comparison, the
   cost of one fmi2GetReal call (the fixed ctypes + FMI layer overhead).
"""

import argparse
import os
import pathlib
import sys
import time

from fmpy import extract, read_model_description, simulate_fmu

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / "tests" / "python"))
from fmu_helpers import Slave, fmu_path  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--stop-time", type=float, default=5.0)
    ap.add_argument("--spacings", type=float, nargs="*", default=[0.0, 0.02, 0.03])
    ap.add_argument("--calls", type=int, default=2000)
    a = ap.parse_args()
    fmu = str(fmu_path())
    print(f"FMU: {fmu}  (cpus: {os.cpu_count()})")

    print(f"\n1. simulate_fmu, channel-pour, {a.stop_time} s simulated, output interval 0.1 s")
    for sp in a.spacings:
        t0 = time.perf_counter()
        r = simulate_fmu(fmu, stop_time=a.stop_time, output_interval=0.1,
                         start_values={"particle_spacing": sp}, output=["flow_distance", "particle_count"])
        wall = time.perf_counter() - t0
        label = "scene's own (0.01 m)" if sp == 0 else f"{sp} m"
        print(f"   spacing {label:22s} wall {wall:7.2f} s  RTF {a.stop_time / wall:7.2f}  "
              f"particles at end {int(r['particle_count'][-1])}  flow {r['flow_distance'][-1]:.3f} m")

    md = read_model_description(fmu)
    unzipdir = extract(fmu)
    print(f"\n2. per-call cost ({a.calls} calls each)")
    for sp in a.spacings:
        s = Slave(unzipdir, md, name=f"bench-{sp}")
        s.init(particle_spacing=sp)
        s.advance(0.5, 0.05)  # some concrete in the formwork
        h = 1e-4
        n = a.calls
        t0 = time.perf_counter()
        for _ in range(n):
            s.step(h)
        step = (time.perf_counter() - t0) / n
        vr = [s.vr["flow_distance"]]
        t0 = time.perf_counter()
        for _ in range(n):
            s.fmu.getReal(vr)
        get = (time.perf_counter() - t0) / n
        count = s.fmu.getInteger([s.vr["particle_count"]])[0]
        label = "0.01 m" if sp == 0 else f"{sp} m"
        print(f"   spacing {label:7s} ({count:4d} particles): fmi2DoStep(h=1e-4) {step * 1e6:9.1f} us/call, "
              f"fmi2GetReal {get * 1e6:6.2f} us/call")
        s.free()


if __name__ == "__main__":
    main()
