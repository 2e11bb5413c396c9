#!/usr/bin/env python3
"""Mutation testing of chosen lines: does the test suite notice a real bug?

Each mutant of tools/mutants.toml replaces one exact piece of one source line (it must occur
exactly once in its file) by a plausible bug. For each mutant the script applies it, builds the
tests that are most likely to catch it (`cargo test --release <tests>`), runs them and restores
the file, whatever happens (also on Ctrl-C). A mutant is

  killed    the tests build and at least one fails,
  survived  the tests build and all pass: a bug the suite lets through,
  unviable  the tests do not build (the mutant is no program; not counted in the score).

Before the mutants, every test command named in the list is run once on the unmutated tree:
a command that fails there would "kill" every mutant, so the script stops instead.

Usage (from the repository root; docs/testing.md):
  python3 tools/mutants.py                 # every mutant, a table on stdout
  python3 tools/mutants.py --only ID,ID    # some of them
  python3 tools/mutants.py --list          # the list, nothing run
  python3 tools/mutants.py --doc docs/testing.md
        # also rewrite the block <!-- BEGIN GENERATED: mutants --> .. <!-- END GENERATED:
        # mutants --> of that file with the table and the score

Exit code 0 when every mutant run was killed (or unviable), 1 when one survived, 2 on bad
usage or a failing baseline.
"""

import argparse
import pathlib
import shlex
import signal
import subprocess
import sys
import time
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent
LIST = ROOT / "tools" / "mutants.toml"
TIMEOUT_S = 1800
BEGIN = "<!-- BEGIN GENERATED: mutants -->"
END = "<!-- END GENERATED: mutants -->"


def load(path):
    with open(path, "rb") as f:
        mutants = tomllib.load(f)["mutant"]
    seen = set()
    for m in mutants:
        for key in ("id", "file", "from", "to", "tests", "bug"):
            if key not in m:
                sys.exit(f"{path}: mutant {m.get('id', '?')}: missing field `{key}`")
        if m["id"] in seen:
            sys.exit(f"{path}: mutant id `{m['id']}` twice")
        seen.add(m["id"])
    return mutants


def cargo(tests, no_run=False):
    cmd = ["cargo", "test", "--release", "-q"] + shlex.split(tests)
    if no_run:
        cmd.append("--no-run")
    try:
        r = subprocess.run(
            cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=TIMEOUT_S
        )
    except subprocess.TimeoutExpired:
        return None, f"timed out after {TIMEOUT_S} s"
    return r.returncode, r.stdout.decode(errors="replace")


def apply(m):
    path = ROOT / m["file"]
    text = path.read_text()
    count = text.count(m["from"])
    if count != 1:
        sys.exit(
            f"{m['file']}: mutant {m['id']}: `{m['from']}` occurs {count} times (must be once); "
            "update tools/mutants.toml"
        )
    path.write_text(text.replace(m["from"], m["to"], 1))
    return path, text


def run_one(m):
    path, original = apply(m)
    try:
        code, out = cargo(m["tests"], no_run=True)
        if code != 0:
            return "unviable", out.strip().splitlines()[-1:] if out else []
        code, out = cargo(m["tests"])
        if code is None:
            return "killed", ["timed out"]
        if code != 0:
            failed = [l for l in out.splitlines() if l.startswith("test ") and "FAILED" in l]
            return "killed", failed[:3]
        return "survived", []
    finally:
        path.write_text(original)


def table(results):
    rows = [
        "| mutant | file | the bug | tests run | verdict |",
        "| --- | --- | --- | --- | --- |",
    ]
    for m, verdict, _ in results:
        rows.append(
            f"| `{m['id']}` | `{m['file']}` | {m['bug']} | `{m['tests']}` | {verdict} |"
        )
    killed = sum(1 for _, v, _ in results if v == "killed")
    counted = sum(1 for _, v, _ in results if v in ("killed", "survived"))
    score = 100.0 * killed / counted if counted else 0.0
    rows.append("")
    rows.append(
        f"Score: {killed} killed of {counted} ({score:.0f} %); "
        f"{sum(1 for _, v, _ in results if v == 'unviable')} unviable."
    )
    return "\n".join(rows), killed, counted


def write_doc(doc, body):
    text = doc.read_text() if doc.exists() else ""
    block = f"{BEGIN}\n{body}\n{END}"
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        text = head + block + tail
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    doc.write_text(text)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", help="comma-separated mutant ids")
    ap.add_argument("--list", action="store_true", help="print the mutants, run nothing")
    ap.add_argument("--doc", type=pathlib.Path, help="Markdown file whose mutants block is rewritten")
    args = ap.parse_args()
    mutants = load(LIST)
    if args.only:
        wanted = set(args.only.split(","))
        unknown = wanted - {m["id"] for m in mutants}
        if unknown:
            print(f"--only: unknown mutant ids {sorted(unknown)}", file=sys.stderr)
            return 2
        mutants = [m for m in mutants if m["id"] in wanted]
    if args.list:
        for m in mutants:
            print(f"{m['id']}: {m['file']}: {m['bug']}  [{m['tests']}]")
        return 0
    # Ctrl-C and SIGTERM unwind through `finally` and restore the mutated file.
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    for tests in dict.fromkeys(m["tests"] for m in mutants):
        code, out = cargo(tests)
        if code != 0:
            print(f"baseline: `cargo test --release {tests}` fails unmutated:\n{out}", file=sys.stderr)
            return 2
        print(f"baseline ok: {tests}", file=sys.stderr)
    results = []
    for i, m in enumerate(mutants, 1):
        start = time.monotonic()
        verdict, detail = run_one(m)
        print(
            f"[{i}/{len(mutants)}] {m['id']}: {verdict} ({time.monotonic() - start:.0f} s) "
            + "; ".join(detail),
            file=sys.stderr,
        )
        results.append((m, verdict, detail))
    body, killed, counted = table(results)
    print(body)
    if args.doc:
        write_doc(args.doc, body)
    return 0 if killed == counted else 1


if __name__ == "__main__":
    sys.exit(main())
