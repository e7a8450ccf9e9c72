#!/usr/bin/env python3
"""Drive the ConcreteMPS FMU from fmpy with a pour schedule and plot the flow
distance against time.

    cargo run --release -p concrete-mps-fmu --bin package-fmu
    python3 -m pip install fmpy==0.3.32 matplotlib   # matplotlib is optional
    python3 examples/fmu_pour_schedule.py [--spacing 0.02] [--stop-time 12] [--out runs/fmu_pour]

The schedule: pour 2 l/s for 5 s, pause 3 s, pour 3 l/s for 4 s. Meanwhile the
concrete stiffens: its yield stress rises linearly from 125 Pa to 250 Pa.
Writes <out>.png (with matplotlib) or <out>.csv (without), and always the CSV.
"""

import argparse
import csv
import os
import pathlib
import sys

import numpy as np
from fmpy import simulate_fmu

ROOT = pathlib.Path(__file__).resolve().parents[1]


def schedule(stop_time):
    """Piecewise-constant pour rate (repeated times mark the jumps) and a ramp of the yield stress."""
    rows = [
        (0.0, 2e-3, 125.0),
        (5.0, 2e-3, None),
        (5.0, 0.0, None),
        (8.0, 0.0, None),
        (8.0, 3e-3, None),
        (stop_time, 3e-3, 250.0),
    ]
    t_end = stop_time

    def ys(t):
        return 125.0 + (250.0 - 125.0) * t / t_end

    sig = np.array(
        [(t, q, ys(t) if y is None else y, 50.0) for t, q, y in rows],
        dtype=[
            ("time", np.float64),
            ("pour_rate", np.float64),
            ("yield_stress", np.float64),
            ("plastic_viscosity", np.float64),
        ],
    )
    return sig


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    default_fmu = pathlib.Path(os.environ.get("CONCRETE_MPS_ROOT", ROOT)) / "target" / "fmu" / "ConcreteMPS.fmu"
    ap.add_argument("--fmu", default=str(default_fmu))
    ap.add_argument("--spacing", type=float, default=0.02, help="particle spacing (m); 0 = the scene's own (0.01 m)")
    ap.add_argument("--stop-time", type=float, default=12.0)
    ap.add_argument("--step", type=float, default=0.05, help="communication step (s)")
    ap.add_argument("--out", default=str(ROOT / "runs" / "fmu_pour_schedule"))
    a = ap.parse_args()
    if a.stop_time <= 8.0:
        sys.exit("--stop-time must be > 8 s (the second pour starts at 8 s)")
    if not pathlib.Path(a.fmu).is_file():
        sys.exit(f"{a.fmu} not found: run `cargo run --release -p concrete-mps-fmu --bin package-fmu`")

    result = simulate_fmu(
        a.fmu,
        stop_time=a.stop_time,
        output_interval=a.step,
        start_values={"particle_spacing": a.spacing},
        input=schedule(a.stop_time),
        output=["pour_rate", "yield_stress", "flow_distance", "poured_volume", "front_velocity", "particle_count"],
    )

    out = pathlib.Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    names = result.dtype.names
    with open(out.with_suffix(".csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in result:
            w.writerow([float(x) if not isinstance(x, (bool, np.bool_)) else int(x) for x in row])
    print(f"wrote {out.with_suffix('.csv')}")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: CSV only")
        return

    t = result["time"]
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    ax[0].plot(t, result["pour_rate"] * 1e3, drawstyle="steps-pre")
    ax[0].set_ylabel("pour rate (l/s)")
    ax[1].plot(t, result["flow_distance"])
    ax[1].set_ylabel("flow distance (m)")
    ax2 = ax[1].twinx()
    ax2.plot(t, result["yield_stress"], color="tab:gray", linestyle="--")
    ax2.set_ylabel("yield stress (Pa)", color="tab:gray")
    ax[2].plot(t, result["poured_volume"] * 1e3)
    ax[2].set_ylabel("poured volume (l)")
    ax[2].set_xlabel("time (s)")
    fig.suptitle(f"ConcreteMPS FMU, channel-pour, spacing {a.spacing} m")
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=120)
    print(f"wrote {out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
