#!/usr/bin/env python3
"""Benchmark A (mass on a car) as a real-time plant in Python, speaking docs/protocol.md.

A plant in another language behind the Rust controller: it reads the scenario file, integrates

    M = [[m1 + m2, m2 cos(alpha)], [m2 cos(alpha), m2]],  f = (0, -k s - d s'),  B = (1, 0)^T,
    M v' = f + B u,   y = x + kappa s

with classical RK4 (the scenario's plant.substeps steps per period, input held), and talks to
funnelrt-controller over iceoryx2 (the PyPI package, the same 0.9.3 as the Rust crate:
shared-memory names embed the version; checked at start). Timing, checks, safe input and logs
are python/protocol_plant.py's, the same as the Rust plant's. Measurement noise and
disturbances of the scenario are not modelled here (A1 has none).

Writes plant.csv and plant.json (the Rust plant's formats) into --out. `funnelrt run
--plant python` starts it; by hand:

    python3 python/plant_a1.py scenarios/a1.toml --services funnelrt/run1234 --out out/a1-rt
"""

import argparse
import math
import sys
import tomllib

import protocol_plant as proto

PROGRAM = "plant_a1.py"


class Car:
    """The mass-on-car model with the scenario's plant parameters, from rest (plant.initial = rest)."""

    n, m = 2, 1

    def __init__(self, p, substeps):
        self.m1, self.m2, self.k, self.d = p["m1"], p["m2"], p["k"], p["d"]
        self.c = math.cos(p["alpha"])
        self.kappa = p["kappa"]
        self.substeps = substeps
        self.q, self.v = [0.0, 0.0], [0.0, 0.0]

    def accel(self, q, v, u):
        a11, a12, a22 = self.m1 + self.m2, self.m2 * self.c, self.m2
        f1, f2 = u, -self.k * q[1] - self.d * v[1]
        det = a11 * a22 - a12 * a12
        return [(a22 * f1 - a12 * f2) / det, (a11 * f2 - a12 * f1) / det]

    def rk4(self, q, v, u, h):
        def f(q, v):
            return v, self.accel(q, v, u)

        def add(x, dx, s):
            return [a + s * b for a, b in zip(x, dx)]

        k1q, k1v = f(q, v)
        k2q, k2v = f(add(q, k1q, h / 2), add(v, k1v, h / 2))
        k3q, k3v = f(add(q, k2q, h / 2), add(v, k2v, h / 2))
        k4q, k4v = f(add(q, k3q, h), add(v, k3v, h))
        q = [q[i] + h / 6 * (k1q[i] + 2 * k2q[i] + 2 * k3q[i] + k4q[i]) for i in range(self.n)]
        v = [v[i] + h / 6 * (k1v[i] + 2 * k2v[i] + 2 * k3v[i] + k4v[i]) for i in range(self.n)]
        return q, v

    def output(self, q):
        return [q[0] + self.kappa * q[1]]

    def measure(self):
        return self.q, self.v, self.output(self.q)

    def truth(self):
        return self.q, self.v, self.output(self.q), 0.0, 0.0

    def step(self, u, _t, hold):
        h = hold / self.substeps
        for _ in range(self.substeps):
            self.q, self.v = self.rk4(self.q, self.v, u[0], h)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    proto.add_arguments(ap)
    args = ap.parse_args()
    iox = proto.import_iceoryx2(PROGRAM)
    with open(args.scenario, "rb") as fh:
        sc = tomllib.load(fh)
    if sc.get("model") != "car":
        print(f"{PROGRAM}: {args.scenario}: model must be \"car\"", file=sys.stderr)
        return 2
    params = dict(sc["params"])
    params.update(sc.get("plant", {}).get("params", {}))
    car = Car(params, sc.get("plant", {}).get("substeps", 1))
    return proto.run(PROGRAM, iox, car, sc, args)


if __name__ == "__main__":
    sys.exit(main())
