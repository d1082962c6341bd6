#!/usr/bin/env bash
# Bootstraps every seed with one preset, then navigates 10 minutes toward a goal 20 m ahead;
# one JSON line per seed: {"preset", "seed", "walk": {...}, "navigate": {...}}.
#   scripts/variant-sweep.sh PRESET [SEEDS (default 1..10)] [JOBS (default 2)]
# PRESET is a shipped preset's name or a preset file.
set -euo pipefail
preset=$1
seeds=${2:-"1 2 3 4 5 6 7 8 9 10"}
jobs=${3:-2}
bin=${GAITCTL:-target/release/gaitctl}
# The physics engine (rapier, or mujoco with a `--features mujoco` gaitctl).
engine=${ENGINE:-rapier}
out=${OUT:-/tmp/aicgait-sweep}
mkdir -p "$out"
one() {
    local preset=$1 seed=$2 bin=$3 out=$4 engine=$5
    local dir="$out/$(basename "$preset" .toml)-$seed"
    local walk nav
    walk=$("$bin" experiment walk --preset "$preset" --seed "$seed" --engine "$engine" --out "$dir" --json)
    nav=$("$bin" experiment navigate --checkpoint "$dir/checkpoint.json" --preset "$preset" --minutes 10 --goal 20,0 --seed "$seed" --engine "$engine" --json)
    echo "{\"preset\": \"$preset\", \"engine\": \"$engine\", \"seed\": $seed, \"walk\": $walk, \"navigate\": $nav}"
}
export -f one
printf '%s\n' $seeds | xargs -P "$jobs" -I{} bash -c "one $preset {} $bin $out $engine"
