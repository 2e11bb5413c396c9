#!/usr/bin/env python3
"""Benchmark A (mass on a car) as a real-time plant in Python, speaking docs/protocol.md.

A plant in another language behind the Rust controller: it reads the scenario file, integrates

    M = [[m1 + m2, m2 cos(alpha)], [m2 cos(alpha), m2]],  f = (0, -k s - d s'),  B = (1, 0)^T,
    M v' = f + B u,   y = x + kappa s

with classical RK4 (the scenario's plant.substeps steps per period, input held), paced to the
wall clock, and talks to funnelrt-controller over iceoryx2 (the PyPI package, the same 0.9.3 as
the Rust crate: shared-memory names embed the version). Timing as the Rust plant: wait for the
controller's first input, align to its deadline grid (publish state k at D_k - T/4, read the
newest input at D_k + T/4), safe input when no new valid input arrived within the timeout.
Measurement noise and disturbances of the scenario are not modelled here (A1 has none).

Writes plant.csv and plant.json (the Rust plant's formats) into --out, so that
`funnelrt run --external-plant --out DIR` records the true state from them.

    python3 python/plant_a1.py scenarios/a1.toml --services funnelrt/run1234 --out out/a1-rt
"""

import argparse
import ctypes
import json
import math
import os
import signal
import sys
import time
import tomllib

import iceoryx2 as iox

# docs/protocol.md, schema 1.
SCHEMA_VERSION = 1
MAX_COORDS = 8
MAX_IO = 4
NO_SEQ = 2**64 - 1
SAFE_INPUT, INPUT_REJECTED, LATE_INPUT = 1, 2, 4
N, M = 2, 1


class PlantState(ctypes.Structure):
    """Rust `funnelrt_shared::msg::PlantState` (248 bytes)."""

    _fields_ = [
        ("schema_version", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("session", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("t", ctypes.c_int64),
        ("stamp", ctypes.c_int64),
        ("input_seq", ctypes.c_uint64),
        ("n", ctypes.c_uint32),
        ("m", ctypes.c_uint32),
        ("q", ctypes.c_double * MAX_COORDS),
        ("v", ctypes.c_double * MAX_COORDS),
        ("y", ctypes.c_double * MAX_IO),
        ("u", ctypes.c_double * MAX_IO),
    ]

    @staticmethod
    def type_name() -> str:
        return "funnelrt::PlantState.v1"


class ControlInput(ctypes.Structure):
    """Rust `funnelrt_shared::msg::ControlInput` (160 bytes)."""

    _fields_ = [
        ("schema_version", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("session", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("state_seq", ctypes.c_uint64),
        ("t", ctypes.c_int64),
        ("deadline", ctypes.c_int64),
        ("stamp", ctypes.c_int64),
        ("m", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("u", ctypes.c_double * MAX_IO),
        ("u_ff", ctypes.c_double * MAX_IO),
        ("u_fb", ctypes.c_double * MAX_IO),
    ]

    @staticmethod
    def type_name() -> str:
        return "funnelrt::ControlInput.v1"


assert ctypes.sizeof(PlantState) == 248 and ctypes.alignment(PlantState) == 8
assert ctypes.sizeof(ControlInput) == 160 and ctypes.alignment(ControlInput) == 8

STOP = False


def on_signal(_signum, _frame):
    global STOP
    STOP = True


def now_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


SPIN_NS = 100_000


def sleep_until(t_ns: int) -> None:
    """Hybrid wait for an absolute CLOCK_MONOTONIC time: sleep, then spin the last 100 us."""
    while not STOP:
        left = t_ns - now_ns()
        if left <= 0:
            return
        if left > SPIN_NS:
            time.sleep((left - SPIN_NS) * 1e-9)


class Car:
    """The mass-on-car model with the scenario's plant parameters."""

    def __init__(self, p):
        self.m1, self.m2, self.k, self.d = p["m1"], p["m2"], p["k"], p["d"]
        self.c = math.cos(p["alpha"])
        self.kappa = p["kappa"]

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
        q = [q[i] + h / 6 * (k1q[i] + 2 * k2q[i] + 2 * k3q[i] + k4q[i]) for i in range(N)]
        v = [v[i] + h / 6 * (k1v[i] + 2 * k2v[i] + 2 * k3v[i] + k4v[i]) for i in range(N)]
        return q, v

    def output(self, q):
        return q[0] + self.kappa * q[1]


def service(node, name, payload):
    # The settings of funnelrt_shared::services::settings: both sides must ask for the same.
    return (
        node.service_builder(iox.ServiceName.new(name))
        .publish_subscribe(payload)
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .enable_safe_overflow(True)
        .max_publishers(2)
        .max_subscribers(4)
        .max_nodes(8)
        .open_or_create()
    )


def fmt(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else ("NaN" if math.isnan(x) else ("inf" if x > 0 else "-inf"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", help="scenario file (model = \"car\")")
    ap.add_argument("--services", default="funnelrt", help="service name prefix")
    ap.add_argument("--out", help="directory for plant.csv and plant.json")
    ap.add_argument("--input-timeout-periods", type=int, default=5)
    ap.add_argument("--safe-input", type=float, default=0.0)
    ap.add_argument("--input-bound", type=float, default=1e3)
    ap.add_argument("--start-timeout", type=float, default=30.0, help="seconds to wait for the controller")
    ap.add_argument("--core", type=int, help="pin to this core")
    args = ap.parse_args()
    if args.core is not None:
        os.sched_setaffinity(0, {args.core})

    with open(args.scenario, "rb") as fh:
        sc = tomllib.load(fh)
    if sc.get("model") != "car":
        print(f"plant_a1.py: {args.scenario}: model must be \"car\"", file=sys.stderr)
        return 2
    params = dict(sc["params"])
    params.update(sc.get("plant", {}).get("params", {}))
    car = Car(params)
    period = round(1e9 / sc.get("control", {}).get("rate_hz", 1000.0))
    t0 = round(sc["horizon"][0] * 1e9)
    steps = round((sc["horizon"][1] - sc["horizon"][0]) * 1e9 / period)
    substeps = sc.get("plant", {}).get("substeps", 1)
    timeout = args.input_timeout_periods * period
    lead = delay = period // 4

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    iox.set_log_level(iox.LogLevel.Error)
    iox.Node.try_cleanup_dead_nodes(iox.ServiceType.Ipc, iox.config.global_config())
    node = (
        iox.NodeBuilder.new()
        .name(iox.NodeName.new("funnelrt_plant_py"))
        .signal_handling_mode(iox.SignalHandlingMode.Disabled)
        .create(iox.ServiceType.Ipc)
    )
    publisher = service(node, f"{args.services}/plant_state", PlantState).publisher_builder().create()
    subscriber = service(node, f"{args.services}/control_input", ControlInput).subscriber_builder().create()

    session = int.from_bytes(os.urandom(8), "little") | 1
    rejected = {"schema_version": 0, "dimension": 0, "non_finite": 0, "out_of_range": 0, "seq_backwards": 0}
    state = {"input": None, "arrival": 0, "last": None, "sessions": 0}

    def poll_input(now):
        """Newest valid input (latest value), checked as the Rust plant checks it."""
        newest = None
        while True:
            sample = subscriber.receive()
            if sample is None:
                break
            newest = ControlInput.from_buffer_copy(sample.payload().contents)
            sample.delete()
        if newest is None:
            return False
        msg = newest
        reason = None
        if msg.schema_version != SCHEMA_VERSION:
            reason = "schema_version"
        elif msg.m != M:
            reason = "dimension"
        elif not all(math.isfinite(msg.u[i]) for i in range(M)):
            reason = "non_finite"
        elif any(abs(msg.u[i]) > args.input_bound for i in range(M)):
            reason = "out_of_range"
        elif state["last"] is not None and state["last"][0] == msg.session and msg.seq < state["last"][1]:
            reason = "seq_backwards"
        if reason is not None:
            rejected[reason] += 1
            return True
        if state["last"] is not None and state["last"] == (msg.session, msg.seq):
            return False
        if state["input"] is None or state["input"].session != msg.session:
            state["sessions"] += 1
        state["last"] = (msg.session, msg.seq)
        state["input"] = msg
        state["arrival"] = now
        return False

    # Wait (bounded) for the controller, then align to its deadline grid.
    give_up = now_ns() + int(args.start_timeout * 1e9)
    first_publish = None
    while now_ns() < give_up and not STOP:
        poll_input(now_ns())
        if state["input"] is not None:
            d = state["input"].deadline
            behind = max(now_ns() - d, 0)
            first_publish = d + (behind // period + 2) * period - lead
            break
        time.sleep(0.001)

    q, v = [0.0, 0.0], [0.0, 0.0]  # A1 starts at rest (plant.initial = rest)
    rows = []
    counters = {"steps": 0, "safe_steps": 0, "late_inputs": 0, "overruns": 0}
    last_step = (NO_SEQ, 0, 0.0)
    first_safe_after_contact, had_input, completed = None, False, False
    end_reason = "no controller input arrived within the start timeout" if first_publish is None else "horizon integrated"
    if first_publish is not None:
        for k in range(steps + 1):
            intended = first_publish + k * period
            sleep_until(intended)
            if STOP:
                end_reason = "termination signal"
                break
            y = car.output(q)
            msg = PlantState(schema_version=SCHEMA_VERSION, status=last_step[1], session=session, seq=k,
                             t=t0 + k * period, stamp=now_ns(), input_seq=last_step[0], n=N, m=M)
            for i in range(N):
                msg.q[i], msg.v[i] = q[i], v[i]
            msg.y[0], msg.u[0] = y, last_step[2]
            sample = publisher.loan_uninit()
            sample.write_payload(msg).send()
            published = msg.stamp
            if published - intended > period // 4:
                counters["overruns"] += 1
            sleep_until(intended + lead + delay)
            if STOP:
                end_reason = "termination signal"
                break
            read = now_ns()
            status = INPUT_REJECTED if poll_input(read) else 0
            inp = state["input"]
            if inp is not None and read - state["arrival"] <= timeout:
                if inp.state_seq != k:
                    status |= LATE_INPUT
                u, uff, ufb, cstat, iseq, answered = inp.u[0], inp.u_ff[0], inp.u_fb[0], inp.status, inp.seq, inp.state_seq
                had_input = True
            else:
                status |= SAFE_INPUT
                u, uff, ufb, cstat, iseq, answered = args.safe_input, 0.0, 0.0, 0, NO_SEQ, NO_SEQ
                if had_input and first_safe_after_contact is None:
                    first_safe_after_contact = k
            rows.append((k, t0 + k * period, published, read, status, iseq, answered, q[0], q[1], v[0], v[1], y, u, uff, ufb, cstat))
            if k == steps:
                completed = True
                break
            if status & SAFE_INPUT:
                counters["safe_steps"] += 1
            if status & LATE_INPUT:
                counters["late_inputs"] += 1
            h = period * 1e-9 / substeps
            for _ in range(substeps):
                q, v = car.rk4(q, v, u, h)
            counters["steps"] += 1
            last_step = (iseq, status, u)

    if args.out:
        os.makedirs(args.out, exist_ok=True)
        seqf = lambda s: "" if s == NO_SEQ else str(s)
        with open(os.path.join(args.out, "plant.csv"), "w") as fh:
            fh.write("seq,t_ns,published_ns,input_read_ns,status,input_seq,answered_state_seq,"
                     "q1,q2,v1,v2,y1,g_norm,gv_norm,u1,uff1,ufb1,control_status\n")
            for (k, t, pub, read, st, iseq, ans, q1, q2, v1, v2, y1, u, uff, ufb, cst) in rows:
                fh.write(f"{k},{t},{pub},{read},{st},{seqf(iseq)},{seqf(ans)},{fmt(q1)},{fmt(q2)},"
                         f"{fmt(v1)},{fmt(v2)},{fmt(y1)},0.0,0.0,{fmt(u)},{fmt(uff)},{fmt(ufb)},{cst}\n")
        report = {
            "period_ns": period, "steps": counters["steps"], "safe_steps": counters["safe_steps"],
            "late_inputs": counters["late_inputs"], "rejected": rejected,
            "controller_sessions": state["sessions"], "io_faults": 0, "overruns": counters["overruns"],
            "first_safe_after_contact": first_safe_after_contact, "completed": completed,
            "end_reason": end_reason, "rt_warnings": ["python plant: SCHED_OTHER, not pinned"],
        }
        with open(os.path.join(args.out, "plant.json"), "w") as fh:
            json.dump(report, fh, indent=2)
            fh.write("\n")
    print(f"plant_a1.py: {end_reason} ({counters['steps']} steps, {counters['safe_steps']} with the safe input, "
          f"{counters['late_inputs']} late inputs, {sum(rejected.values())} rejected)", file=sys.stderr)
    return 0 if completed else 1


if __name__ == "__main__":
    sys.exit(main())
