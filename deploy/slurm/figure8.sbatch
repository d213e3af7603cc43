#!/usr/bin/env bash
# Figure 8 on a Slurm cluster: one array task per shard, then a merge.
#
#   cargo build --release -p atx            # once, on a shared filesystem
#   mkdir -p results/logs                   # before sbatch: Slurm opens the
#                                           # --output file before this script runs
#   sbatch deploy/slurm/figure8.sbatch      # 16 shards (--array=0-15)
#   # when the array is done:
#   ./target/release/atx merge results/shards/* -o results/figure8
#
# Or chain the merge automatically:
#   jid=$(sbatch --parsable deploy/slurm/figure8.sbatch)
#   sbatch --dependency=afterok:$jid --output=results/logs/merge-%j.out \
#       --wrap "./target/release/atx merge results/shards/* -o results/figure8"
#
# Arguments after the script name go to `atx figure8` (the shipped
# configuration when there are none), and sbatch options on the command line
# override the #SBATCH lines below, e.g. a smoke test in 3 shards:
#   sbatch --array=0-2 --cpus-per-task=1 deploy/slurm/figure8.sbatch --quick
# The shard count is the array's size when the array is 0..N-1. To run some
# shards again (an array task run again continues its shard's directory),
# name the split: ATX_SHARDS=16 sbatch --array=3,7 deploy/slurm/figure8.sbatch
# with the same arguments as before.
#
# Paths are relative to the job's working directory (the submit directory,
# or sbatch --chdir): shards go to results/shards/I, logs to results/logs.
# ATX names another binary (default ./target/release/atx).
#
# Each shard runs a deterministic slice of the runs (job j belongs to shard
# j mod N) and writes only its own directory; every run's random stream
# depends on (seed, curve, run index) only, so the merged results are
# identical to a single-machine run (deploy/slurm/local-cluster.sh checks
# this on a one-node cluster). Each shard also solves the auxiliary tasks
# (deterministic), so shards need no communication. The logs get a plain
# progress line every 5 s (ATX_PROGRESS_INTERVAL sets the interval); merge
# checks that no shard is missing (each records shard.json).
#SBATCH --job-name=figure8
#SBATCH --array=0-15
#SBATCH --cpus-per-task=4
#SBATCH --mem=2G
#SBATCH --time=00:30:00
#SBATCH --output=results/logs/figure8-%A_%a.out

set -euo pipefail
task=${SLURM_ARRAY_TASK_ID:?"not an array task: submit with sbatch --array=0-(N-1)"}
if [[ -n ${ATX_SHARDS:-} ]]; then
    shards=$ATX_SHARDS
elif [[ ${SLURM_ARRAY_TASK_MIN} == 0 && ${SLURM_ARRAY_TASK_MAX} == $((SLURM_ARRAY_TASK_COUNT - 1)) ]]; then
    shards=$SLURM_ARRAY_TASK_COUNT
else
    echo "figure8.sbatch: the array (${SLURM_ARRAY_TASK_MIN}-${SLURM_ARRAY_TASK_MAX}, ${SLURM_ARRAY_TASK_COUNT} tasks) is not 0..N-1; set ATX_SHARDS=N to name the split" >&2
    exit 2
fi
mkdir -p results/shards
exec "${ATX:-./target/release/atx}" figure8 \
    --shard "${task}/${shards}" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" \
    -o "results/shards/${task}" \
    "$@"
