#!/usr/bin/env bash
# Realtime tick lateness with the loop at SCHED_FIFO against nice 0, in one session: rounds
# alternate between the two, each a realtime stack of TICKS ticks whose learner fits twice
# (2 increments of 30 babbling periods), with a CPU hog on every core (busy loops) throughout.
# Prints each round's clock report (ticks, skipped, lateness p50/p99/max). Needs root (FIFO).
#   scripts/sched-bench.sh [TICKS (default 12000)] [ROUNDS (default 2)]
set -euo pipefail
ticks=${1:-12000}
rounds=${2:-2}
bin=${GAITCTL:-target/release/gaitctl}
hogs=()
for _ in $(seq "$(nproc)"); do
    ( while :; do :; done ) &
    hogs+=($!)
done
trap 'kill "${hogs[@]}" 2>/dev/null' EXIT
for r in $(seq "$rounds"); do
    for sched in fifo other; do
        dir=/tmp/aicgait-sched-$sched-$r
        rm -rf "$dir"
        "$bin" up --sim --clock realtime --sched "$sched" --domain "sched-$sched-$r" \
            --state-dir "$dir" --until-tick "$ticks" --increments 2 --babble-periods 30 \
            --track-periods 10 2>/dev/null
        echo "{\"sched\": \"$sched\", \"round\": $r, \"clock\": $(cat "$dir/clock-report.json")}"
    done
done
