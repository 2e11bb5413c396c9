#!/usr/bin/env python3
"""Recordings of `funnelrt simulate` for every scenario x controller, and their comparison.

A change that must not alter what the programs compute is checked with two commands:

    tools/recordings.py record /tmp/before      # with the build before the change
    tools/recordings.py record /tmp/after       # with the build after it
    tools/recordings.py compare /tmp/before /tmp/after

`record` runs `target/release/funnelrt simulate SCENARIO --controller C --out DIR/S-C` for the
five scenarios of `scenarios/` and the five controllers; a combination the program refuses is
listed with its message in `DIR/refused.txt` (and compared too: the same refusals before and
after). `compare` prints one row per recording: `identical` when every file is byte-for-byte
equal, otherwise the largest |delta u| over every input column of run.csv (u, u_ff, u_fb), the
largest |delta| of any other column, and whether every number of summary.json agrees to 4
significant digits. It exits non-zero when a recording is missing, when max |delta u| exceeds
the tolerance (`--tolerance`, default 1e-12) or a summary figure differs in its 4th digit.
"""

import argparse
import csv
import json
import math
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
SCENARIOS = ["a1", "a2", "a2-mismatch", "b-nominal", "b-mismatch"]
CONTROLLERS = ["none", "ff", "fb", "ff+fb", "ff+lqr"]
FILES = ["run.csv", "summary.json", "plot.svg"]


def record(out: pathlib.Path, binary: pathlib.Path) -> int:
    out.mkdir(parents=True, exist_ok=True)
    refused = []
    for s in SCENARIOS:
        for c in CONTROLLERS:
            run_dir = out / f"{s}-{c}"
            cmd = [str(binary), "simulate", str(ROOT / "scenarios" / f"{s}.toml"),
                   "--controller", c, "--out", str(run_dir)]
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0 and not (run_dir / "run.csv").exists():
                message = done.stderr.strip().splitlines()
                refused.append(f"{s} {c}: {message[-1] if message else done.returncode}")
                print(f"refused  {s:12} {c:7} {refused[-1]}")
            else:
                print(f"recorded {s:12} {c:7} (exit {done.returncode})")
    (out / "refused.txt").write_text("".join(line + "\n" for line in refused))
    return 0


def numbers(value, prefix=""):
    """Every number of a JSON value with its path."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return
    if isinstance(value, (int, float)):
        yield prefix, float(value)
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from numbers(v, f"{prefix}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from numbers(v, f"{prefix}[{i}]")


def same_to_4_digits(a: float, b: float) -> bool:
    if a == b or (math.isnan(a) and math.isnan(b)):
        return True
    return f"{a:.3e}" == f"{b:.3e}"


def compare_run(before: pathlib.Path, after: pathlib.Path, tolerance: float):
    if all((before / f).read_bytes() == (after / f).read_bytes() for f in FILES):
        return True, "identical"
    with open(before / "run.csv") as fb, open(after / "run.csv") as fa:
        rb, ra = list(csv.reader(fb)), list(csv.reader(fa))
    if rb[0] != ra[0] or len(rb) != len(ra):
        return False, f"run.csv shape differs ({len(rb)} against {len(ra)} rows)"
    header = rb[0]
    inputs = [i for i, h in enumerate(header) if h.startswith(("u", "uff", "ufb"))]
    du = dother = 0.0
    for row_b, row_a in zip(rb[1:], ra[1:]):
        for i, (x, y) in enumerate(zip(row_b, row_a)):
            d = abs(float(x) - float(y))
            if math.isnan(d):
                d = 0.0 if math.isnan(float(x)) and math.isnan(float(y)) else math.inf
            if i in inputs:
                du = max(du, d)
            else:
                dother = max(dother, d)
    sb = dict(numbers(json.loads((before / "summary.json").read_text())))
    sa = dict(numbers(json.loads((after / "summary.json").read_text())))
    differing = [k for k in sb.keys() | sa.keys()
                 if k not in sb or k not in sa or not same_to_4_digits(sb[k], sa[k])]
    ok = du <= tolerance and not differing
    text = (f"max |du| {du:.2e}, max |d other| {dother:.2e}, summary to 4 digits: "
            + ("equal" if not differing else "DIFFERS in " + ", ".join(sorted(differing))))
    return ok, text


def compare(before: pathlib.Path, after: pathlib.Path, tolerance: float) -> int:
    failed = 0
    refused_b = (before / "refused.txt").read_text()
    refused_a = (after / "refused.txt").read_text()
    if refused_b != refused_a:
        print("refusals differ:\n" + refused_b + "against\n" + refused_a)
        failed += 1
    for s in SCENARIOS:
        for c in CONTROLLERS:
            name = f"{s}-{c}"
            b, a = before / name, after / name
            if not b.exists() and not a.exists():
                print(f"{name:22} refused before and after")
                continue
            if not b.exists() or not a.exists():
                print(f"{name:22} MISSING in {'before' if not b.exists() else 'after'}")
                failed += 1
                continue
            ok, text = compare_run(b, a, tolerance)
            print(f"{name:22} {'ok  ' if ok else 'FAIL'} {text}")
            failed += not ok
    return 1 if failed else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("record", help="run every scenario x controller into DIR")
    r.add_argument("dir", type=pathlib.Path)
    r.add_argument("--bin", type=pathlib.Path, default=ROOT / "target/release/funnelrt",
                   help="the funnelrt binary (default: target/release/funnelrt)")
    c = sub.add_parser("compare", help="compare two directories written by `record`")
    c.add_argument("before", type=pathlib.Path)
    c.add_argument("after", type=pathlib.Path)
    c.add_argument("--tolerance", type=float, default=1e-12,
                   help="largest allowed |delta u| where files differ (default 1e-12)")
    args = parser.parse_args()
    if args.command == "record":
        return record(args.dir, args.bin)
    return compare(args.before, args.after, args.tolerance)


if __name__ == "__main__":
    sys.exit(main())
