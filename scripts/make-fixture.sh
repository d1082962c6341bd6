#!/usr/bin/env bash
# Regenerates the learned test fixture in tests/fixtures/short-walk/: a short bootstrap of
# the default preset on flat ground, made by the gaitctl arguments in its command.txt (two
# increments of 60 babbling and 10 tracking periods). It is plumbing, not a walker: tests of
# deployment use it instead of paying for a bootstrap each. A test fails when the fixture no
# longer matches what this makes (the algorithm changed): run this, then commit the files.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=tests/fixtures/short-walk
# shellcheck disable=SC2046 # the arguments are words
cargo run --release --quiet --bin gaitctl -- $(cat "$dir/command.txt") --out "$dir"
