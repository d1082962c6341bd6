#!/usr/bin/env bash
# `turn --deg 45` during a turngo navigation, on 10 seeds: per seed a bootstrap with the walking
# preset, then 3 minutes toward (20 m, 0) with examples/scenarios/turn-45.toml (the operator turns
# the robot 45° by hand after one minute). One JSON line per seed: {"seed", "navigate"}; the
# navigation's "turns" say how many periods the heading error took to return below 20°.
#   scripts/turn-seeds.sh [SEEDS (default 1..10)]
set -euo pipefail
seeds=${1:-"1 2 3 4 5 6 7 8 9 10"}
bin=${GAITCTL:-target/release/gaitctl}
out=${OUT:-/tmp/aicgait-turn-seeds}
mkdir -p "$out"
one() {
    local seed=$1 bin=$2 out=$3
    local dir="$out/walk-$seed"
    "$bin" experiment walk --seed "$seed" --out "$dir" --json > "$dir.walk.json"
    local nav
    nav=$("$bin" experiment navigate --checkpoint "$dir/checkpoint.json" --minutes 3 --goal 20,0 \
        --seed "$seed" --scenario examples/scenarios/turn-45.toml --json)
    echo "{\"seed\": $seed, \"navigate\": $nav}"
}
export -f one
printf '%s\n' $seeds | xargs -P "${JOBS:-2}" -I{} bash -c "one {} $bin $out"
