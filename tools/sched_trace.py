#!/usr/bin/env python3
"""Attributes the late wake-ups of a `funnelrt run` to the tasks that held the CPU.

Reads a directory written by tools/sched_trace.sh (trace.txt: ftrace sched_switch and
sched_wakeup with the CLOCK_MONOTONIC trace clock; run/controller.csv and run/plant.csv: the
recording; stat.before/after: /proc/stat) and prints, for the control loop's window only:

- each CPU's steal time during the run (time the hypervisor ran something else);
- every wake-up of a SCHED_FIFO `funnelrt` thread that reached the CPU more than --threshold-us
  later, grouped by the task that held the CPU when the wake-up came (on a kernel booted with
  preempt=none a task inside the kernel keeps the CPU until it returns to user space or
  reschedules, whatever the woken thread's priority);
- the controller cycles that woke more than --threshold-us late and the plant periods whose
  input did not answer their own state, each with the delays that overlap it.

Exit status 1 when the directory lacks a file, 0 otherwise (this is a report, not a check).
"""

import argparse
import bisect
import collections
import csv
import os
import re
import sys

EVENT = re.compile(r"^\s*(.+?)-(\d+)\s+\[(\d+)\]\s+\S+\s+([\d.]+): (\w+): (.*)$")
SWITCH_IN = re.compile(r"next_comm=(.*) next_pid=(\d+) next_prio=(\d+)")


def read_events(path, start_ns, end_ns):
    events = []
    with open(path) as f:
        for line in f:
            m = EVENT.match(line)
            if not m:
                continue
            _comm, _pid, cpu, ts, name, rest = m.groups()
            t = int(round(float(ts) * 1e9))
            if start_ns <= t <= end_ns:
                events.append((t, int(cpu), name, rest))
    events.sort()
    return events


def steal_ms(before, after):
    """Per CPU steal (8th field of /proc/stat, in clock ticks) during the run, in ms."""
    tick_ms = 1000.0 / os.sysconf("SC_CLK_TCK")

    def read(path):
        with open(path) as f:
            return {p[0]: int(p[8]) for p in (line.split() for line in f)}

    b, a = read(before), read(after)
    return {cpu: (a[cpu] - b[cpu]) * tick_ms for cpu in b}


def preemption_mode():
    try:
        with open("/sys/kernel/debug/sched/preempt") as f:
            return f.read().strip() + " (debugfs)"
    except OSError:
        pass
    with open("/proc/cmdline") as f:
        m = re.search(r"\bpreempt=(\S+)", f.read())
    return f"preempt={m.group(1)} (kernel command line)" if m else "not given on the command line"


def delays_of(events, threshold_ns):
    """(woken_ns, running_ns, cpu, holder) for each wake-up of a SCHED_FIFO funnelrt thread
    that reached its CPU more than threshold_ns later."""
    rt = set()
    for _t, _c, name, rest in events:
        if name == "sched_switch":
            m = SWITCH_IN.search(rest)
            if m.group(1) == "funnelrt" and int(m.group(3)) < 100:
                rt.add(int(m.group(2)))
    holder, woken, out = {}, {}, []
    for t, cpu, name, rest in events:
        if name == "sched_wakeup":
            pid = int(re.search(r" pid=(\d+)", rest).group(1))
            target = int(re.search(r"target_cpu=(\d+)", rest).group(1))
            if pid in rt and pid not in woken:
                woken[pid] = (t, holder.get(target, "?"))
        elif name == "sched_switch":
            m = SWITCH_IN.search(rest)
            pid = int(m.group(2))
            holder[cpu] = m.group(1)
            if pid in woken:
                w, h = woken.pop(pid)
                if t - w > threshold_ns:
                    out.append((w, t, cpu, h))
    return rt, out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", help="the OUT_DIR of tools/sched_trace.sh")
    ap.add_argument("--threshold-us", type=float, default=30.0, help="a wake-up later than this counts (default 30)")
    args = ap.parse_args()
    d = args.dir
    for name in ("trace.txt", "run/controller.csv", "run/plant.csv", "stat.before", "stat.after"):
        if not os.path.exists(os.path.join(d, name)):
            print(f"sched_trace.py: {os.path.join(d, name)} not found (a directory of tools/sched_trace.sh?)", file=sys.stderr)
            return 1
    with open(os.path.join(d, "run/controller.csv")) as f:
        cycles = list(csv.DictReader(f))
    with open(os.path.join(d, "run/plant.csv")) as f:
        periods = list(csv.DictReader(f))
    loop0, loop1 = int(cycles[0]["deadline_ns"]), int(cycles[-1]["deadline_ns"])
    threshold = int(args.threshold_us * 1e3)
    events = read_events(os.path.join(d, "trace.txt"), loop0 - 10**7, loop1 + 10**7)
    rt, delays = delays_of(events, threshold)
    print(f"kernel preemption: {preemption_mode()}")
    for name in ("load.before", "load.after"):
        path = os.path.join(d, name)
        if os.path.exists(path):
            print(f"{name}: {open(path).read().strip()}")
    print("steal during the run: " + ", ".join(f"{c} {ms:.0f} ms" for c, ms in steal_ms(os.path.join(d, "stat.before"), os.path.join(d, "stat.after")).items()))
    print(f"control loop {(loop1 - loop0) / 1e9:.3f} s, {len(cycles)} cycles; SCHED_FIFO funnelrt threads {sorted(rt)}; {len(events)} trace events")
    by_holder = collections.defaultdict(list)
    for w, t, cpu, h in delays:
        by_holder[(cpu, h)].append((t - w) / 1e3)
    print(f"wake-ups that reached the CPU more than {args.threshold_us:g} us late, by the task that held it:")
    for (cpu, h), v in sorted(by_holder.items(), key=lambda kv: -sum(kv[1])):
        print(f"  cpu{cpu} {h:>18}: {len(v):5d}, total {sum(v):9.1f} us, max {max(v):8.1f} us")
    starts = [x[0] for x in delays]

    def overlapping(a, b):
        i = bisect.bisect_right(starts, b)
        found = {f"cpu{x[2]} {x[3]}" for x in delays[max(0, i - 64):i] if x[1] >= a}
        return " + ".join(sorted(found)) or "no delay traced (a late timer or a short one)"

    late = collections.Counter()
    for c in cycles:
        dl, wake = int(c["deadline_ns"]), int(c["wake_ns"])
        if wake - dl > threshold:
            late[overlapping(dl - 100_000, wake)] += 1
    print(f"controller cycles woken more than {args.threshold_us:g} us late: {sum(late.values())}")
    for k, n in late.most_common():
        print(f"  {n:5d}  {k}")
    unanswered = collections.Counter()
    for p in periods[1:]:
        if p["answered_state_seq"] != p["seq"] and p["published_ns"]:
            end = int(p["input_read_ns"]) if p["input_read_ns"] else int(p["published_ns"]) + 100_000
            unanswered[overlapping(int(p["published_ns"]) - 200_000, end)] += 1
    print(f"plant periods whose input did not answer their own state: {sum(unanswered.values())}")
    for k, n in unanswered.most_common():
        print(f"  {n:5d}  {k}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
