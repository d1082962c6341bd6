#!/usr/bin/env bash
# Table I's closed-multi protocol on more seeds than `gaitctl experiment table1` runs: per seed a
# bootstrap, then 30 minutes toward (100 m, 100 m) with no paralysis and with one leg held from
# minute 3 to 21. One JSON line per seed: {"preset", "seed", "walk", "none", "held": {...}}.
#   scripts/table1-seeds.sh [PRESET (default: the walking preset)] [SEEDS (default 1..10)] [LEG (default L2)]
set -euo pipefail
preset=${1:-phantomx-sim-meanref-clip-window2}
seeds=${2:-"1 2 3 4 5 6 7 8 9 10"}
leg=${3:-L2}
bin=${GAITCTL:-target/release/gaitctl}
# The physics engine (rapier, or mujoco with a `--features mujoco` gaitctl).
engine=${ENGINE:-rapier}
out=${OUT:-/tmp/aicgait-table1-seeds}
mkdir -p "$out"
one() {
    local preset=$1 seed=$2 leg=$3 bin=$4 out=$5 engine=$6
    local dir="$out/$(basename "$preset" .toml)-$seed"
    local walk none held
    walk=$("$bin" experiment walk --preset "$preset" --seed "$seed" --engine "$engine" --out "$dir" --json)
    local nav=("$bin" experiment navigate --checkpoint "$dir/checkpoint.json" --preset "$preset"
        --minutes 30 --goal 100,100 --seed "$seed" --engine "$engine" --json)
    none=$("${nav[@]}")
    held=$("${nav[@]}" --paralyse "$leg" --from 3m --to 21m)
    echo "{\"preset\": \"$preset\", \"seed\": $seed, \"walk\": $walk, \"none\": $none, \"held\": $held}"
}
export -f one
printf '%s\n' $seeds | xargs -P "${JOBS:-2}" -I{} bash -c "one $preset {} $leg $bin $out $engine"
