#!/usr/bin/env python3
"""MuJoCo as a real-time plant speaking docs/protocol.md behind the unchanged Rust controller:
the scenario's own mechanism file for `model = "PATH.xml"` (python/mjcf_mujoco.py: the file the
controller's model was read from, [plant.params] applied by element name and attribute, the
MJCF settings below written into it; coordinates are the file's, MuJoCo's own), or benchmark B
(five-bar with elastic tool) for `model = "fivebar"`.

For benchmark B MuJoCo reads mechanisms/fivebar.xml with the scenario's five-bar parameters
written into it by element name and attribute (python/mjcf_mujoco.py's BuiltinFiveBar: link
lengths, masses, inertias, the tool's spring and damper; the built-in model's absolute angles
mapped to the file's relative ones). Either is stepped with MuJoCo's own integrator (settings
and their measured accuracy: docs/plants.md), one `mj_step(..., nstep)` call per control
period. Timing,
input checks, safe input and plant.csv / plant.json are python/protocol_plant.py's, the same as
the Rust plant's; plant.json adds `step_time_us` (MuJoCo's step time per period) and
`loop_gap_max_m` (the largest loop-closure violation ‖P1 − P2‖ seen).

--plant picks what of the scenario's [plant] section applies, as funnelrt-plant's --plant:
scenario (parameters, disturbances, noise), nominal, perturbed, disturbed, noisy. Disturbance
forces act on our coordinates and are mapped to MuJoCo's joints (Tᵀ f). Measurement noise has
the scenario's standard deviations, drawn from numpy's PCG64 seeded with the scenario's seed
(not the Rust plant's stream). The initial state is --q0/--v0 (our coordinates; `funnelrt run
--plant mujoco` passes the Rust plant's initial state), else the rest configuration.

    funnelrt run scenarios/b-mismatch.toml --plant mujoco     (starts this script)
    python3 python/plant_mujoco.py scenarios/b-nominal.toml --services funnelrt/run1234 --out OUT
"""

import argparse
import sys
import tomllib

import numpy as np

import mjcf_mujoco
import protocol_plant as proto

PROGRAM = "plant_mujoco.py"


def floats(text: str):
    return [float(x) for x in text.split(",")]


class MujocoPlant:
    """The protocol's model object (python/protocol_plant.py) around a FileMujoco (a
    BuiltinFiveBar for benchmark B; n coordinates, m inputs)."""

    def __init__(self, sim, n, m, q0, v0, t0, disturbances, noise):
        self.sim = sim
        self.n, self.m = n, m
        self.disturbances = disturbances
        self.q_std = noise.get("q_std", 0.0)
        self.y_std = noise.get("y_std", 0.0)
        self.rng = np.random.default_rng(noise.get("seed", 0))
        self.loop_gap_max = 0.0
        sim.set_state(q0, v0, t0)

    def measure(self):
        q, v, y = self.sim.q(), self.sim.v(), self.sim.tip()
        if self.q_std > 0.0:
            q = q + self.q_std * self.rng.standard_normal(self.n)
        if self.y_std > 0.0:
            y = y + self.y_std * self.rng.standard_normal(self.m)
        return q, v, y

    def truth(self):
        gap = self.sim.loop_gap()
        self.loop_gap_max = max(self.loop_gap_max, gap)
        return self.sim.q(), self.sim.v(), self.sim.tip(), gap, self.sim.loop_gap_rate()

    def step(self, u, t, hold):
        force = np.zeros(self.n)
        for d in self.disturbances:
            if t >= d["t_start"]:
                force[d["coordinate"]] += d["value"]
        self.sim.step(u, force, hold)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    proto.add_arguments(ap)
    ap.add_argument("--plant", default="scenario", choices=["scenario", "nominal", "perturbed", "disturbed", "noisy"])
    ap.add_argument("--q0", type=floats, help="initial q (B: θ1,θ2,φ1,φ2,ψ in rad; a file: its joints) [default: rest]")
    ap.add_argument("--v0", type=floats, help="initial v (rad/s) [default: 0]")
    mjcf_mujoco.add_setting_arguments(ap)
    args = ap.parse_args()
    iox = proto.import_iceoryx2(PROGRAM)
    try:
        import mujoco  # noqa: F401
    except ImportError as e:
        print(f"{PROGRAM}: cannot import mujoco ({e}); install it with `python3 -m pip install mujoco`",
              file=sys.stderr)
        return 2
    with open(args.scenario, "rb") as fh:
        sc = tomllib.load(fh)
    file_model = mjcf_mujoco.is_file_model(sc)
    if sc.get("model") != "fivebar" and not file_model:
        print(f"{PROGRAM}: {args.scenario}: model must be \"fivebar\" (benchmark B) or a mechanism file \"PATH.xml\"",
              file=sys.stderr)
        return 2
    plant_spec = sc.get("plant", {})
    perturbed = args.plant in ("scenario", "perturbed")
    disturbances = plant_spec.get("disturbance", []) if args.plant in ("scenario", "disturbed") else []
    noise = plant_spec.get("noise", {}) if args.plant in ("scenario", "noisy") else {}
    settings = mjcf_mujoco.settings_from(args)
    if file_model:
        path = mjcf_mujoco.file_path(args.scenario, sc)
        try:
            sim = mjcf_mujoco.FileMujoco(path, plant_spec.get("params", {}) if perturbed else {}, **settings)
        except (OSError, ValueError) as e:
            print(f"{PROGRAM}: {args.scenario}: {path}: {e}", file=sys.stderr)
            return 2
        n, m = sim.n, sim.m
        q0, v0 = np.array(sc.get("rest", {}).get("q", [0.0] * n), dtype=float), np.zeros(n)
    else:
        p = mjcf_mujoco.fivebar_params(sc, nominal=not perturbed)
        sim = mjcf_mujoco.BuiltinFiveBar(p, mjcf_mujoco.spring_rest_angle(sc), **settings)
        n, m = sim.n, sim.m
        q0, v0 = mjcf_mujoco.fivebar_rest_state(sc, p)
    if args.q0 is not None:
        q0 = np.array(args.q0)
    if args.v0 is not None:
        v0 = np.array(args.v0)
    if len(q0) != n or len(v0) != n:
        print(f"{PROGRAM}: --q0 and --v0 need {n} comma-separated numbers", file=sys.stderr)
        return 2
    _, t0, _ = proto.grid(sc)
    model = MujocoPlant(sim, n, m, q0, v0, t0 * 1e-9, disturbances, noise)
    extra = {"mujoco": {"version": mujoco.__version__, **settings}}
    code = proto.run(PROGRAM, iox, model, sc, args, extra_report=extra)
    if args.out:
        # The loop-gap maximum is known only after the run: add it to plant.json.
        import json
        import os

        path = os.path.join(args.out, "plant.json")
        with open(path) as fh:
            report = json.load(fh)
        report["loop_gap_max_m"] = model.loop_gap_max
        with open(path, "w") as fh:
            json.dump(report, fh, indent=2)
            fh.write("\n")
    return code


if __name__ == "__main__":
    sys.exit(main())
