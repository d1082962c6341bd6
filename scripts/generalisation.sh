#!/usr/bin/env bash
# The generalisation checks of issue 4, 3 seeds each, with the default (walking) preset. Needs the
# straight-ahead checkpoints of `scripts/variant-sweep.sh phantomx-sim-meanref-clip-window2` in $SWEEP.
# One JSON line per run: {"check", "seed", "goal", "result": {...}}.
set -euo pipefail
bin=${GAITCTL:-target/release/gaitctl}
# The physics engine (rapier, or mujoco with a `--features mujoco` gaitctl).
engine=${ENGINE:-rapier}
sweep=${SWEEP:-/tmp/aicgait-sweep}/phantomx-sim-meanref-clip-window2
out=${OUT:-/tmp/aicgait-generalise}
mkdir -p "$out"
run() {
    local check=$1 seed=$2 goal=$3; shift 3
    echo "{\"check\": \"$check\", \"engine\": \"$engine\", \"seed\": $seed, \"goal\": \"$goal\", \"result\": $("$bin" "$@" --engine "$engine" --json)}"
}
export -f run
export bin engine
{
for seed in 1 2 3; do
    # Bootstrapped on rough ground toward a goal 40° to either side.
    echo "run walk-rough-left $seed 15.32,12.86 experiment walk --terrain rough --seed $seed --goal 15.32,12.86 --out $out/rough-left-$seed"
    echo "run walk-rough-right $seed 15.32,-12.86 experiment walk --terrain rough --seed $seed --goal 15.32,-12.86 --out $out/rough-right-$seed"
    # 10 minutes toward a goal 60° to either side, a leg held from minute 1 to 6.
    echo "run navigate-60-left-L1 $seed 10,17.32 experiment navigate --checkpoint $sweep-$seed/checkpoint.json --minutes 10 --seed $seed --goal 10,17.32 --paralyse L1 --from 1m --to 6m"
    echo "run navigate-60-right-R3 $seed 10,-17.32 experiment navigate --checkpoint $sweep-$seed/checkpoint.json --minutes 10 --seed $seed --goal 10,-17.32 --paralyse R3 --from 1m --to 6m"
    # anygo toward a goal 30° to the side.
    echo "run anygo-30 $seed 17.32,10 experiment navigate --checkpoint $sweep-$seed/checkpoint.json --minutes 10 --seed $seed --goal 17.32,10 --strategy anygo"
done
} | xargs -P "${JOBS:-2}" -I{} bash -c "{}"
