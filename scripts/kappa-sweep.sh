#!/usr/bin/env bash
# Per preset file and seed 1..10: walk, navigate 10 min toward (20, 0), and 30 min toward
# (100, 100) with no paralysis and with L2 held (minute 3-21). One JSON line per seed.
#   scripts/kappa-sweep.sh PRESET.toml ...
cd "$(dirname "$0")/.."
bin=${GAITCTL:-target/release/gaitctl}
for f in "$@"; do
  for s in 1 2 3 4 5 6 7 8 9 10; do
    d=${OUT:-/tmp/aicgait-kappa}/$(basename $f .toml)-$s
    w=$($bin experiment walk --preset $f --seed $s --out $d --json)
    n10=$($bin experiment navigate --preset $f --checkpoint $d/checkpoint.json --minutes 10 --goal 20,0 --seed $s --json)
    n30=$($bin experiment navigate --preset $f --checkpoint $d/checkpoint.json --minutes 30 --goal 100,100 --seed $s --json)
    m30=$($bin experiment navigate --preset $f --checkpoint $d/checkpoint.json --minutes 30 --goal 100,100 --seed $s --paralyse L2 --json)
    echo "{\"preset\":\"$f\",\"seed\":$s,\"walk\":$w,\"nav10\":$n10,\"nav30\":$n30,\"mid30\":$m30}"
  done
done
