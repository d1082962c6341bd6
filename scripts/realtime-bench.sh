#!/usr/bin/env bash
# Two realtime stacks side by side for 10 minutes (60 000 ticks) of the default bootstrap:
# A as it is (its learner fits at tick 37 500), B with its learner stopped (SIGSTOP) from the
# start. Prints each clock's report (clock-report.json): ticks, skipped ticks, lateness p50/p99/max.
#   scripts/realtime-bench.sh [TICKS (default 60000)]
set -euo pipefail
ticks=${1:-60000}
bin=${GAITCTL:-target/release/gaitctl}
rm -rf /tmp/aicgait-rt-a /tmp/aicgait-rt-b
"$bin" up --sim --clock realtime --domain rt-a --state-dir /tmp/aicgait-rt-a --until-tick "$ticks" 2>/dev/null &
"$bin" up --sim --clock realtime --domain rt-b --state-dir /tmp/aicgait-rt-b --until-tick "$ticks" 2>/dev/null &
until [ -s /tmp/aicgait-rt-b/supervisor.json ] && grep -q '"learner"' /tmp/aicgait-rt-b/supervisor.json; do sleep 0.2; done
sleep 1
pid=$(python3 -c "import json;print([p['pid'] for p in json.load(open('/tmp/aicgait-rt-b/supervisor.json'))['processes'] if p['name']=='learner'][0])")
kill -STOP "$pid"
wait
echo "with the learner:";    cat /tmp/aicgait-rt-a/clock-report.json; echo
echo "learner stopped:";     cat /tmp/aicgait-rt-b/clock-report.json; echo
