#!/usr/bin/env bash
# Table I on a Slurm cluster: the walks as one array job, the navigations as another that waits
# for it, then the table. Each array task runs one line of a job list that
# `gaitctl experiment table1 --plan DIR` wrote (docs/RESULTS.md, "Table I split into jobs").
#   scripts/table1-slurm.sh DIR            # submits; GAITCTL is the binary the jobs run
# On one machine with GNU parallel instead:
#   parallel -j2 < DIR/walk.jobs && parallel -j2 < DIR/navigate.jobs && gaitctl experiment table1 --collect DIR
set -euo pipefail
dir=$(cd "$1" && pwd)
export GAITCTL=${GAITCTL:-$(command -v gaitctl)}
walks=$(wc -l < "$dir/walk.jobs")
navs=$(wc -l < "$dir/navigate.jobs")
# One job-list line per array task; a task's own log in DIR/logs.
mkdir -p "$dir/logs"
task='sed -n "${SLURM_ARRAY_TASK_ID}p" "$JOBS" | bash'
w=$(sbatch --parsable --job-name=table1-walk --array=1-"$walks" --cpus-per-task=1 --time=01:00:00 \
    --output="$dir/logs/walk-%a.log" --export=ALL,JOBS="$dir/walk.jobs" --wrap="$task")
n=$(sbatch --parsable --job-name=table1-navigate --array=1-"$navs" --cpus-per-task=1 --time=01:00:00 \
    --dependency=afterok:"$w" --output="$dir/logs/navigate-%a.log" \
    --export=ALL,JOBS="$dir/navigate.jobs" --wrap="$task")
sbatch --job-name=table1-collect --dependency=afterany:"$n" --output="$dir/logs/collect.log" \
    --wrap="\"$GAITCTL\" experiment table1 --collect \"$dir\""
echo "submitted: walks $w, navigations $n; the table lands in $dir/table1.md"
