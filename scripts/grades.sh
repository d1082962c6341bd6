#!/usr/bin/env bash
# Issue 17's measurements (docs/RESULTS.md, "Ground it never saw"), one JSON line per run:
#   tripod  the hand-tuned tripod, 10 minutes straight ahead on every grade
#   nav     the flat-trained controllers of SWEEP (`scripts/variant-sweep.sh
#           phantomx-sim-meanref-clip-window2`, seeds 1–10) navigating 10 minutes toward a goal
#           20 m ahead on every grade, AIC gait updates only
#   onsite  K increments of on-site learning on ONSITE ground from each flat-trained checkpoint
#           (`walk --resume --more-increments K`), then the result navigating on ONSITE and flat
#   ENGINE=rapier SWEEP=/tmp/aicgait-sweep OUT=/tmp/aicgait-grades scripts/grades.sh tripod nav onsite
set -euo pipefail
bin=${GAITCTL:-target/release/gaitctl}
engine=${ENGINE:-rapier}
sweep=${SWEEP:-/tmp/aicgait-sweep}/phantomx-sim-meanref-clip-window2
out=${OUT:-/tmp/aicgait-grades}
grades=${GRADES:-"flat tiles:0.5cm rough:0.5cm rough:1cm rough:1.5cm pavement slope:3 steps"}
seeds=${SEEDS:-"1 2 3 4 5 6 7 8 9 10"}
onsite=${ONSITE:-rough:1.5cm}
ks=${KS:-"1 2"}
# Extra walk flags for the on-site increments, e.g. "--babble-sigma 0.1", and navigate flags for
# its results (e.g. "--preset FILE" for a preset file of the checkpoint's name).
walk_flags=${WALK_FLAGS:-}
nav_flags=${NAV_FLAGS:-}
jobs=${JOBS:-2}
mkdir -p "$out"
export bin engine sweep out onsite walk_flags nav_flags

tripod() {
    echo "{\"engine\": \"$engine\", \"terrain\": \"$1\", \"tripod\": $("$bin" sim tripod --engine "$engine" --terrain "$1" --seconds 600 --json)}"
}
nav() {
    local t=$1 s=$2
    echo "{\"engine\": \"$engine\", \"terrain\": \"$t\", \"seed\": $s, \"navigate\": $("$bin" experiment navigate --checkpoint "$sweep-$s/checkpoint.json" --minutes 10 --goal 20,0 --seed "$s" --engine "$engine" --terrain "$t" --json 2>/dev/null)}"
}
onsite() {
    local k=$1 s=$2
    local dir="$out/onsite-$engine-$onsite-k$k-$s"
    local walk there flat
    # shellcheck disable=SC2086
    walk=$("$bin" experiment walk --resume "$sweep-$s/checkpoint.json" --more-increments "$k" $walk_flags --terrain "$onsite" --seed "$s" --engine "$engine" --out "$dir" --json 2>/dev/null)
    # shellcheck disable=SC2086
    there=$("$bin" experiment navigate --checkpoint "$dir/checkpoint.json" $nav_flags --minutes 10 --goal 20,0 --seed "$s" --engine "$engine" --terrain "$onsite" --json 2>/dev/null)
    # shellcheck disable=SC2086
    flat=$("$bin" experiment navigate --checkpoint "$dir/checkpoint.json" $nav_flags --minutes 10 --goal 20,0 --seed "$s" --engine "$engine" --json 2>/dev/null)
    echo "{\"engine\": \"$engine\", \"onsite\": \"$onsite\", \"k\": $k, \"flags\": \"$walk_flags $nav_flags\", \"seed\": $s, \"walk\": $walk, \"navigate_onsite\": $there, \"navigate_flat\": $flat}"
}
export -f tripod nav onsite
for part in "$@"; do
    case $part in
        tripod) printf '%s\n' $grades | xargs -P "$jobs" -I{} bash -c 'tripod {}' ;;
        nav) for t in $grades; do for s in $seeds; do echo "$t $s"; done; done | xargs -P "$jobs" -L 1 bash -c 'nav "$0" "$1"' ;;
        onsite) for k in $ks; do for s in $seeds; do echo "$k $s"; done; done | xargs -P "$jobs" -L 1 bash -c 'onsite "$0" "$1"' ;;
        *) echo "grades.sh: unknown part \`$part\`: expected tripod, nav or onsite" >&2; exit 2 ;;
    esac
done
