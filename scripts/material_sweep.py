#!/usr/bin/env python3
"""Run a scene at the edges of the material ranges and tabulate what held.

Each case is one `concrete-mps run` with command-line overrides (one thread,
no plots); the table gives, per case, the steps and mean step, the largest
PPE and viscous iteration counts over the steps series.csv samples (one per
0.01 s), the flow distance, the largest speed at the end, the particles that
left the domain box (`escaped`: in `lflow` water overtops the 0.15 m end wall
and falls outside, which is the scene, not a leak; in a closed tank it must
be 0) and whether a NaN was seen. It answers issue 6's
"the largest beta ratio, viscosity, time step that still work" with measured
figures instead of a guess.

    python3 scripts/material_sweep.py                      # lflow, 2 s
    python3 scripts/material_sweep.py --scene dam-break --model bingham --end-time 1
    python3 scripts/material_sweep.py --json runs/sweep.json

Standard library only; the binary is target/release/concrete-mps (build it
first: cargo build --release -p concrete-mps).
"""

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# (label, overrides): the default, then one value at a time at or near its
# range's edge (solver/src/limits.rs), then the stiffest pair.
CASES = [
    ("default", {}),
    ("beta 1e-4", {"beta": 1e-4}),
    ("beta 1e-6", {"beta": 1e-6}),
    ("beta 1e-9 (range min)", {"beta": 1e-9}),
    ("eta 1e3 Pa s", {"plastic-viscosity": 1e3}),
    ("eta 1e5 Pa s", {"plastic-viscosity": 1e5}),
    ("eta 1e7 Pa s", {"plastic-viscosity": 1e7}),
    ("eta 1e9 Pa s (range max)", {"plastic-viscosity": 1e9}),
    ("eta 1e9, beta 1e-9", {"plastic-viscosity": 1e9, "beta": 1e-9}),
    ("tau 1e6 Pa (range max)", {"yield-stress": 1e6}),
    ("tau 1e6, beta 1e-9: all plug, eta_0 5e10 Pa s", {"yield-stress": 1e6, "beta": 1e-9}),
    ("tau 1e6, beta 1e-9, eta 1e9: eta_0 1e18 Pa s", {"yield-stress": 1e6, "beta": 1e-9, "plastic-viscosity": 1e9}),
    ("rho 0.01 kg/m3 (range min)", {"density": 1e-2}),
    ("rho 1e5 kg/m3 (range max)", {"density": 1e5}),
    ("water: tau 0, eta 1e-3, rho 1000", {"yield-stress": 0, "plastic-viscosity": 1e-3, "density": 1000}),
    ("tau 0, eta 1e-6 (range min), rho 1000", {"yield-stress": 0, "plastic-viscosity": 1e-6, "density": 1000}),
]


def run_case(binary, scene, end_time, model, overrides, out):
    cmd = [str(binary), "run", scene, "--end-time", str(end_time), "--no-plots", "--quiet", "--out", str(out)]
    if model:
        cmd += ["--model", model]
    for k, v in overrides.items():
        cmd += [f"--{k}", repr(float(v))]
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    row = {"cmd": " ".join(cmd[1:]), "rc": p.returncode, "wall_s": wall}
    if p.returncode != 0:
        row["error"] = (p.stderr.strip().splitlines() or ["(no message)"])[-1]
        return row
    summary = json.loads((out / "summary.json").read_text())
    ppe = visc = 0
    with open(out / "series.csv", newline="") as f:
        for r in csv.DictReader(f):
            ppe = max(ppe, int(r["ppe_iterations"]))
            visc = max(visc, int(r["viscosity_iterations"]))
    steps = summary["steps"]
    row.update(
        steps=steps,
        mean_dt_s=summary["simulated_time_s"] / steps if steps else 0.0,
        max_ppe_iterations=ppe,
        max_viscosity_iterations=visc,
        flow_distance_m=summary["flow_distance_m"],
        max_speed_m_s=summary["max_speed_m_s"],
        escaped=summary["escaped_particles"],
        nan=summary["nan_detected"],
        unyielded_fraction=summary["unyielded_fraction"],
    )
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="lflow")
    ap.add_argument("--end-time", type=float, default=2.0)
    ap.add_argument("--model", help="material model for every case (a Newtonian scene refuses a yield stress)")
    ap.add_argument("--binary", default=str(ROOT / "target/release/concrete-mps"))
    ap.add_argument("--json", help="also write the rows to this file")
    a = ap.parse_args()
    if not Path(a.binary).is_file():
        sys.exit(f"{a.binary} not found: cargo build --release -p concrete-mps")
    rows = []
    print("| case | steps | mean dt (ms) | PPE it (max, sampled) | visc it (max, sampled) | flow (m) | max speed at end (m/s) | unyielded | escaped | NaN | wall (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, overrides) in enumerate(CASES):
            row = run_case(a.binary, a.scene, a.end_time, a.model, overrides, Path(tmp) / str(i))
            row["case"] = label
            rows.append(row)
            if "error" in row:
                print(f"| {label} | refused or failed: {row['error']} | | | | | | | | | {row['wall_s']:.1f} |")
            else:
                print(
                    f"| {label} | {row['steps']} | {row['mean_dt_s'] * 1e3:.3f} | {row['max_ppe_iterations']}"
                    f" | {row['max_viscosity_iterations']} | {row['flow_distance_m']:.4f} | {row['max_speed_m_s']:.3f}"
                    f" | {row['unyielded_fraction']:.3f} | {row['escaped']} | {row['nan']} | {row['wall_s']:.1f} |",
                    flush=True,
                )
    if a.json:
        Path(a.json).write_text(json.dumps({"scene": a.scene, "model": a.model, "end_time_s": a.end_time, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
