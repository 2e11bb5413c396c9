"""The plant side of docs/protocol.md in Python, shared by every Python plant.

What each plant supplies is a model object (dimensions, measure, truth, step); this module does
the rest exactly as the Rust plant process (plant/process/src): the iceoryx2 0.9.3 ports with the
settings of funnelrt_wire::services, the wait for the controller's first input and the
alignment to its deadline grid (publish state k at D_k − T/4, read the newest input at
D_k + T/4, hold it over [t_k, t_k + T)), the input checks (schema, dimension, finite, bound,
sequence), the safe input when no fresh valid input arrived within the timeout, and
plant.csv / plant.json in the Rust plant's formats in --out.

A model object has
    n, m                      coordinates and inputs/outputs
    measure() -> (q, v, y)    what the sensors report at the current state
    truth() -> (q, v, y, g_norm, gv_norm)   the true state, for plant.csv
    step(u, t, hold)          advance from t (s) by hold (s) with u held
"""

import ctypes
import json
import math
import os
import signal
import sys
import time

REQUIRED_ICEORYX2 = "0.9.3"

# docs/protocol.md, schema 1.
SCHEMA_VERSION = 1
MAX_COORDS = 8
MAX_IO = 4
NO_SEQ = 2**64 - 1
SAFE_INPUT, INPUT_REJECTED, LATE_INPUT = 1, 2, 4
SPIN_NS = 100_000


def import_iceoryx2(program: str):
    """The iceoryx2 module, or exit 2 with what to install: peers of another version do not see
    each other (the shared-memory names embed it), so a mismatch must stop the plant at start."""
    try:
        from importlib.metadata import PackageNotFoundError, version

        try:
            found = version("iceoryx2")
        except PackageNotFoundError:
            found = None
        if found != REQUIRED_ICEORYX2:
            what = "is not installed" if found is None else f"is version {found}"
            print(f"{program}: the Python package iceoryx2 {what}; the Rust side uses "
                  f"{REQUIRED_ICEORYX2}: install it with "
                  f"`python3 -m pip install iceoryx2=={REQUIRED_ICEORYX2}`", file=sys.stderr)
            sys.exit(2)
        import iceoryx2
    except ImportError as e:
        print(f"{program}: cannot import iceoryx2 ({e}); install it with "
              f"`python3 -m pip install iceoryx2=={REQUIRED_ICEORYX2}`", file=sys.stderr)
        sys.exit(2)
    return iceoryx2


class PlantState(ctypes.Structure):
    """Rust `funnelrt_wire::msg::StateMsg` (248 bytes)."""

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
    """Rust `funnelrt_wire::msg::ControlInput` (160 bytes)."""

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


SPIN = {"ns": SPIN_NS}


def sleep_until(t_ns: int) -> None:
    """Wait for an absolute CLOCK_MONOTONIC time: sleep, then spin the last 100 us (no spin at
    SCHED_FIFO: a spinning real-time process would starve its core)."""
    while not STOP:
        left = t_ns - now_ns()
        if left <= 0:
            return
        if left > SPIN["ns"]:
            time.sleep((left - SPIN["ns"]) * 1e-9)


def elevate(args) -> list:
    """SCHED_FIFO at --priority and mlockall, as the Rust processes ask (unless --no-rt); the
    warnings of what could not be had."""
    if args.no_rt:
        return ["SCHED_OTHER (--no-rt)"]
    warnings = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.priority))
        SPIN["ns"] = 0
    except OSError as e:
        warnings.append(f"SCHED_FIFO {args.priority} refused ({e}): SCHED_OTHER")
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(1 | 2) != 0:  # MCL_CURRENT | MCL_FUTURE
        warnings.append(f"mlockall failed: {os.strerror(ctypes.get_errno())}")
    return warnings


def add_arguments(ap) -> None:
    """The plant options every Python plant shares (as funnelrt-plant's)."""
    ap.add_argument("scenario", help="scenario file")
    ap.add_argument("--services", default="funnelrt", help="service name prefix")
    ap.add_argument("--out", help="directory for plant.csv and plant.json")
    ap.add_argument("--input-timeout-periods", type=int, default=5)
    ap.add_argument("--safe-input", type=float, default=0.0)
    ap.add_argument("--input-bound", type=float, default=1e3)
    ap.add_argument("--start-timeout", type=float, default=30.0, help="seconds to wait for the controller")
    ap.add_argument("--core", type=int, help="pin to this core")
    ap.add_argument("--priority", type=int, default=80, help="SCHED_FIFO priority (1..99), used when permitted")
    ap.add_argument("--no-rt", action="store_true", help="stay SCHED_OTHER and do not lock memory")


def fmt(x: float) -> str:
    x = float(x)
    return repr(x) if math.isfinite(x) else ("NaN" if math.isnan(x) else ("inf" if x > 0 else "-inf"))


def service(iox, node, name, payload):
    # The settings of funnelrt_wire::services::settings: both sides must ask for the same.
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


def grid(scenario: dict):
    """(period ns, t0 ns, steps) of the scenario's control grid."""
    period = round(1e9 / scenario.get("control", {}).get("rate_hz", 1000.0))
    t0 = round(scenario["horizon"][0] * 1e9)
    steps = round((scenario["horizon"][1] - scenario["horizon"][0]) * 1e9 / period)
    return period, t0, steps


def run(program: str, iox, model, scenario: dict, args, extra_report=None) -> int:
    """Runs `model` in real time behind the controller (see the module docs); exit code."""
    n, m = model.n, model.m
    period, t0, steps = grid(scenario)
    timeout = args.input_timeout_periods * period
    lead = delay = period // 4
    if args.core is not None:
        os.sched_setaffinity(0, {args.core})
    rt_warnings = elevate(args)
    for w in rt_warnings:
        print(f"{program}: warning: {w}", file=sys.stderr)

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
    publisher = service(iox, node, f"{args.services}/plant_state", PlantState).publisher_builder().create()
    subscriber = service(iox, node, f"{args.services}/control_input", ControlInput).subscriber_builder().create()

    session = int.from_bytes(os.urandom(8), "little") | 1
    rejected = {"schema_version": 0, "dimension": 0, "non_finite": 0, "out_of_range": 0, "seq_backwards": 0}
    state = {"input": None, "arrival": 0, "last": None, "sessions": 0}

    def poll_input(now):
        """Newest valid input (latest value), checked as the Rust plant checks it; True when rejected."""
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
        elif msg.m != m:
            reason = "dimension"
        elif not all(math.isfinite(msg.u[i]) for i in range(m)):
            reason = "non_finite"
        elif any(abs(msg.u[i]) > args.input_bound for i in range(m)):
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

    rows = []
    step_ns = []
    counters = {"steps": 0, "safe_steps": 0, "late_inputs": 0, "overruns": 0}
    last_step = (NO_SEQ, 0, [0.0] * m)
    first_safe_after_contact, had_input, completed = None, False, False
    end_reason = "no controller input arrived within the start timeout" if first_publish is None else "horizon integrated"
    if first_publish is not None:
        for k in range(steps + 1):
            intended = first_publish + k * period
            sleep_until(intended)
            if STOP:
                end_reason = "termination signal"
                break
            q, v, y = model.measure()
            msg = PlantState(schema_version=SCHEMA_VERSION, status=last_step[1], session=session, seq=k,
                             t=t0 + k * period, stamp=now_ns(), input_seq=last_step[0], n=n, m=m)
            for i in range(n):
                msg.q[i], msg.v[i] = q[i], v[i]
            for i in range(m):
                msg.y[i], msg.u[i] = y[i], last_step[2][i]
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
                u, uff, ufb = list(inp.u[:m]), list(inp.u_ff[:m]), list(inp.u_fb[:m])
                cstat, iseq, answered = inp.status, inp.seq, inp.state_seq
                had_input = True
            else:
                status |= SAFE_INPUT
                u, uff, ufb = [args.safe_input] * m, [0.0] * m, [0.0] * m
                cstat, iseq, answered = 0, NO_SEQ, NO_SEQ
                if had_input and first_safe_after_contact is None:
                    first_safe_after_contact = k
            rows.append((k, t0 + k * period, published, read, status, iseq, answered, model.truth(), u, uff, ufb, cstat))
            if k == steps:
                completed = True
                break
            if status & SAFE_INPUT:
                counters["safe_steps"] += 1
            if status & LATE_INPUT:
                counters["late_inputs"] += 1
            before = time.perf_counter_ns()
            model.step(u, (t0 + k * period) * 1e-9, period * 1e-9)
            step_ns.append(time.perf_counter_ns() - before)
            counters["steps"] += 1
            last_step = (iseq, status, u)

    if args.out:
        write_logs(args.out, n, m, rows, {
            "period_ns": period, "steps": counters["steps"], "safe_steps": counters["safe_steps"],
            "late_inputs": counters["late_inputs"], "rejected": rejected,
            "controller_sessions": state["sessions"], "io_faults": 0, "overruns": counters["overruns"],
            "first_safe_after_contact": first_safe_after_contact, "completed": completed,
            "end_reason": end_reason, "rt_warnings": rt_warnings,
            "step_time_us": step_time_summary(step_ns), **(extra_report or {}),
        })
    print(f"{program}: {end_reason} ({counters['steps']} steps, {counters['safe_steps']} with the safe input, "
          f"{counters['late_inputs']} late inputs, {sum(rejected.values())} rejected)", file=sys.stderr)
    return 0 if completed else 1


def step_time_summary(step_ns):
    """p50, p99 and max of the model's step time per period (us), for plant.json."""
    if not step_ns:
        return None
    s = sorted(step_ns)
    pick = lambda f: s[min(len(s) - 1, int(f * len(s)))] * 1e-3
    return {"p50": pick(0.5), "p99": pick(0.99), "max": s[-1] * 1e-3}


def write_logs(out: str, n: int, m: int, rows, report: dict) -> None:
    """plant.csv and plant.json in the format of plant/process/src/record.rs."""
    os.makedirs(out, exist_ok=True)
    seqf = lambda s: "" if s == NO_SEQ else str(s)
    header = ["seq", "t_ns", "published_ns", "input_read_ns", "status", "input_seq", "answered_state_seq"]
    header += [f"q{i}" for i in range(1, n + 1)] + [f"v{i}" for i in range(1, n + 1)]
    header += [f"y{i}" for i in range(1, m + 1)] + ["g_norm", "gv_norm"]
    for prefix in ("u", "uff", "ufb"):
        header += [f"{prefix}{i}" for i in range(1, m + 1)]
    header.append("control_status")
    with open(os.path.join(out, "plant.csv"), "w") as fh:
        fh.write(",".join(header) + "\n")
        for (k, t, pub, read, st, iseq, ans, truth, u, uff, ufb, cst) in rows:
            q, v, y, g_norm, gv_norm = truth
            fields = [str(k), str(t), str(pub), str(read), str(st), seqf(iseq), seqf(ans)]
            fields += [fmt(x) for x in (*q, *v, *y, g_norm, gv_norm, *u, *uff, *ufb)]
            fields.append(str(cst))
            fh.write(",".join(fields) + "\n")
    with open(os.path.join(out, "plant.json"), "w") as fh:
        json.dump(report, fh, indent=2)
        fh.write("\n")
