#!/bin/bash
# Where a `funnelrt run` loses its periods to the scheduler: records the kernel's sched_switch
# and sched_wakeup events (ftrace, in a private instance `funnelrt-sched` so the global trace
# is left as it is) and each CPU's steal time (/proc/stat) around one run, then attributes
# every late wake-up of the two SCHED_FIFO loop threads to the task that held their CPU
# (tools/sched_trace.py). Root only (tracefs).
#
#   tools/sched_trace.sh OUT_DIR [funnelrt run arguments...]
#
# e.g. the tuned 10 kHz mode of docs/benchmarks.md:
#   tools/sched_trace.sh /tmp/st scenarios/b-mismatch-10khz.toml --controller ff+fb \
#     --table /tmp/b10.fft --spin-us 40 --plant-spin-us 30 --input-phase 0.5
#
# OUT_DIR receives run/ (the recording, with controller.csv and plant.csv), trace.txt, the
# /proc/stat lines and the load average before and after, and report.txt (the attribution).
# The trace clock is CLOCK_MONOTONIC, the clock of the recordings' *_ns columns.
set -euo pipefail
usage() { sed -n '2,16p' "$0" | sed 's/^# \{0,1\}//'; }
if [[ ${1:-} == -h || ${1:-} == --help ]]; then
  usage
  exit 0
fi
if [[ $# -lt 2 ]]; then
  usage >&2
  echo "sched_trace.sh: needs OUT_DIR and the arguments of funnelrt run (at least the scenario)" >&2
  exit 2
fi
root=$(cd "$(dirname "$0")/.." && pwd)
out=$1
shift
bin=${FUNNELRT_BIN:-$root/target/release/funnelrt}
tracefs=/sys/kernel/tracing
[[ -d $tracefs/instances ]] || { echo "sched_trace.sh: $tracefs/instances not found (tracefs not mounted, or not root)" >&2; exit 1; }
inst=$tracefs/instances/funnelrt-sched
mkdir -p "$out"
mkdir "$inst" || { echo "sched_trace.sh: cannot create $inst (another trace running?)" >&2; exit 1; }
cleanup() { echo 0 >"$inst/tracing_on" 2>/dev/null || true; echo >"$inst/set_event" 2>/dev/null || true; rmdir "$inst" 2>/dev/null || true; }
trap cleanup EXIT
echo 0 >"$inst/tracing_on"
echo 40000 >"$inst/buffer_size_kb"   # per CPU; a 10 kHz run of 3 s needs ≈ 15 MB
echo mono >"$inst/trace_clock"
echo sched:sched_switch >"$inst/set_event"
echo sched:sched_wakeup >>"$inst/set_event"
grep -E '^cpu[0-9]+ ' /proc/stat >"$out/stat.before"
cat /proc/loadavg >"$out/load.before"
echo 1 >"$inst/tracing_on"
status=0
"$bin" run "$@" --out "$out/run" >"$out/run.log" 2>&1 || status=$?
echo 0 >"$inst/tracing_on"
grep -E '^cpu[0-9]+ ' /proc/stat >"$out/stat.after"
cat /proc/loadavg >"$out/load.after"
cat "$inst/trace" >"$out/trace.txt"
grep -h 'dropped events\|^overrun' "$inst"/per_cpu/cpu*/stats >"$out/trace-stats.txt"
[[ $status -eq 0 ]] || echo "sched_trace.sh: funnelrt run exited with $status (see $out/run.log)" >&2
python3 "$root/tools/sched_trace.py" "$out" | tee "$out/report.txt"
exit $status
