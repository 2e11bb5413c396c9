#!/bin/bash
# Heap allocations of a running controller, counted from outside the process: uprobes on libc's
# malloc, calloc, realloc and posix_memalign (the binaries use the system allocator), read with
# `perf stat -p` over a window inside the control loop of a `funnelrt run`. Root only (uprobes).
#
#   tools/alloc_uprobes.sh [SCENARIO] [CONTROLLER] [DELAY_S] [WINDOW_S]
#
# defaults: scenarios/b-mismatch.toml ff+fb 1.5 1. DELAY_S after the controller process
# appears (its setup takes a fraction of a second; the loop then runs the scenario's horizon in
# real time, 3 s for B), the counters run for WINDOW_S. The check that the probes see the
# process: DELAY_S = 2.5, WINDOW_S = 3 reaches past the loop into the writing of the recording,
# which allocates. The probes are removed at the end.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
scenario=${1:-$root/scenarios/b-mismatch.toml}
controller=${2:-ff+fb}
delay=${3:-1.5}
window=${4:-1}
bin=${FUNNELRT_BIN:-$root/target/release/funnelrt}
libc=$(ldd "$bin" | awk '/libc\.so/ {print $3}')
events=()
for f in malloc calloc realloc posix_memalign; do
  perf probe -q -x "$libc" --add "alloc_$f=$f" >/dev/null 2>&1 || true
  events+=("probe_libc:alloc_$f")
done
out=$(mktemp -d)
cleanup() { perf probe -q --del 'probe_libc:alloc_*' >/dev/null 2>&1 || true; rm -rf "$out"; }
trap cleanup EXIT
"$bin" run "$scenario" --controller "$controller" --out "$out/run" >"$out/run.log" 2>&1 &
launcher=$!
pid=
for _ in $(seq 1 400); do
  pid=$(ps --ppid "$launcher" -o pid=,args= | awk '$3 == "controller" {print $1}' | head -1 || true)
  [ -n "$pid" ] && break
  sleep 0.05
done
[ -n "$pid" ] || { echo "alloc_uprobes: no controller process appeared" >&2; exit 1; }
sleep "$delay"
perf stat -x, -e "$(IFS=,; echo "${events[*]}")" -p "$pid" -- sleep "$window" 2>&1 \
  | awk -F, -v d="$delay" -v w="$window" '{print "controller " $3 ": " $1 " calls in " w " s from " d " s"}'
wait "$launcher" || { echo "alloc_uprobes: the run failed" >&2; tail -5 "$out/run.log" >&2; exit 1; }
grep -h '^timing:' "$out/run.log" || true
