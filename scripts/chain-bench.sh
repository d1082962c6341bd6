#!/usr/bin/env bash
# The tick's whole chain (clock → aic → HAL → simulator → HAL and pose reader → clock) of a
# realtime stack, p50/p99, with the event wait and with `--wait spin:50`, each unpinned and
# pinned (the whole stack on the last CPU, `taskset`), in one session: rounds alternate.
#   scripts/chain-bench.sh [TICKS (default 3000)] [ROUNDS (default 2)]
set -euo pipefail
ticks=${1:-3000}
rounds=${2:-2}
bin=${GAITCTL:-target/release/gaitctl}
last=$(( $(nproc) - 1 ))
for r in $(seq "$rounds"); do
    for wait in event spin:50; do
        for pin in unpinned pinned; do
            name="ch-${wait/:/}-${pin:0:3}-$r"
            dir=/tmp/aicgait-$name
            rm -rf "$dir"
            run=("$bin" up --sim --clock realtime --wait "$wait" --domain "$name" --state-dir "$dir" --until-tick $(( ticks + 600 )))
            [ "$pin" = pinned ] && run=(taskset -c "$last" "${run[@]}")
            "${run[@]}" 2>/dev/null &
            up=$!
            sleep 3 # the soft start and the first ticks
            m=$("$bin" bench chain --domain "$name" --ticks "$ticks")
            wait "$up"
            echo "{\"wait\": \"$wait\", \"pin\": \"$pin\", \"round\": $r, \"chain\": $m}"
        done
    done
done
