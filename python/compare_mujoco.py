#!/usr/bin/env python3
"""Open-loop agreement of MuJoCo with our DAE plant (docs/plants.md): mechanisms/fivebar.xml
with the scenario's parameters for `model = "fivebar"`, the scenario's own file for `model =
"PATH.xml"` (python/mjcf_mujoco.py, the nominal file: run it on a scenario whose plant is the
model).

Runs `funnelrt simulate SCENARIO --controller ff` (our DAE plant, projected RK4, under the
feedforward u_ff alone), then feeds the recorded input, held over each period, to the MuJoCo
model from the same initial state, and prints one JSON line per MJCF
setting: the largest tip difference ‖T_mujoco − T_dae‖ over the horizon (m), the largest loop
gap ‖P1 − P2‖ MuJoCo shows (m) and MuJoCo's step time per control period (us, wall clock of
`mj_step` only, on this machine as loaded).

    python3 python/compare_mujoco.py --funnelrt target/release/funnelrt            (the chosen settings)
    python3 python/compare_mujoco.py --funnelrt target/release/funnelrt --sweep    (the table of docs/plants.md)
"""

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
import tomllib

import numpy as np

import mjcf_mujoco

# The alternatives of docs/plants.md: (timestep, integrator, solref, solimp).
LOOSE = (0.9, 0.95, 0.001, 0.5, 2.0)  # MuJoCo's default solimp
STIFF = (0.9999, 0.9999, 0.001, 0.5, 2.0)
SWEEP = [
    (1e-3, "RK4", (0.02, 1.0), LOOSE),
    (1e-3, "RK4", (2e-3, 1.0), LOOSE),
    (1e-3, "RK4", (2e-3, 1.0), STIFF),
    (1e-3, "implicitfast", (2e-3, 1.0), STIFF),
    (1e-3, "Euler", (2e-3, 1.0), STIFF),
    (2.5e-4, "implicitfast", (5e-4, 1.0), STIFF),
    (2.5e-4, "RK4", (5e-4, 1.0), STIFF),
    (1e-4, "RK4", (2e-4, 1.0), STIFF),
]


def load_run(path, n, m):
    """(t, u, y, q0, v0) of a run.csv of a model with n coordinates and m inputs."""
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    col = lambda name: np.array([float(r[name]) for r in rows])
    t = col("t")
    u = np.stack([col(f"u{i}") for i in range(1, m + 1)], axis=1)
    y = np.stack([col(f"y{i}") for i in range(1, m + 1)], axis=1)
    q0 = np.array([float(rows[0][f"q{i}"]) for i in range(1, n + 1)])
    v0 = np.array([float(rows[0][f"v{i}"]) for i in range(1, n + 1)])
    return t, u, y, q0, v0


def simulator(scenario_path, scenario, settings):
    """MuJoCo's model of the scenario's nominal mechanism with `settings`."""
    if mjcf_mujoco.is_file_model(scenario):
        return mjcf_mujoco.FileMujoco(mjcf_mujoco.file_path(scenario_path, scenario), {}, **settings)
    p = mjcf_mujoco.fivebar_params(scenario, nominal=True)
    return mjcf_mujoco.BuiltinFiveBar(p, mjcf_mujoco.spring_rest_angle(scenario), **settings)


def compare(sim, run):
    """The figures of one MJCF setting against the recorded DAE run."""
    t, u, y, q0, v0 = run
    sim.set_state(q0, v0, t[0])
    tip_diff, gap, step_s = 0.0, 0.0, 0.0
    for k in range(len(t)):
        tip_diff = max(tip_diff, float(np.linalg.norm(sim.tip() - y[k])))
        gap = max(gap, sim.loop_gap())
        if k + 1 < len(t):
            before = time.perf_counter()
            sim.step(u[k], np.zeros(len(q0)), t[k + 1] - t[k])
            step_s += time.perf_counter() - before
    return {
        "horizon_s": float(t[-1] - t[0]),
        "max_tip_diff_m": tip_diff,
        "max_loop_gap_m": gap,
        "step_us_per_period": step_s / max(1, len(t) - 1) * 1e6,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", default=os.path.join(os.path.dirname(__file__), "..", "scenarios", "b-nominal.toml"))
    ap.add_argument("--funnelrt", default="funnelrt", help="the funnelrt executable")
    ap.add_argument("--work", help="directory for the DAE run [default: a temporary one]")
    ap.add_argument("--sweep", action="store_true", help="every setting of docs/plants.md's table")
    mjcf_mujoco.add_setting_arguments(ap)
    args = ap.parse_args()
    with open(args.scenario, "rb") as fh:
        scenario = tomllib.load(fh)
    work = args.work or tempfile.mkdtemp(prefix="funnelrt-compare-mujoco-")
    sim = subprocess.run([args.funnelrt, "simulate", args.scenario, "--controller", "ff", "--out", work],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if sim.returncode != 0:
        print(f"compare_mujoco.py: funnelrt simulate failed: {sim.stderr.strip()}", file=sys.stderr)
        return 1
    if args.sweep:
        cases = [dict(timestep=h, integrator=i, solref=r, solimp=s) for h, i, r, s in SWEEP]
    else:
        cases = [mjcf_mujoco.settings_from(args)]
    for settings in cases:
        sim = simulator(args.scenario, scenario, settings)
        run = load_run(os.path.join(work, "run.csv"), len(sim.q()), len(sim.data.ctrl))
        print(json.dumps({**settings, **compare(sim, run)}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
