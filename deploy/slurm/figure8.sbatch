#!/usr/bin/env bash
# Figure 8 on a Slurm cluster: one array task per shard, then a merge.
#
#   cargo build --release -p atx            # once, on a shared filesystem
#   sbatch deploy/slurm/figure8.sbatch      # 16 shards
#   # when the array is done:
#   ./target/release/atx merge results/shards/* -o results/figure8
#
# Or chain the merge automatically:
#   jid=$(sbatch --parsable deploy/slurm/figure8.sbatch)
#   sbatch --dependency=afterok:$jid --wrap "./target/release/atx merge results/shards/* -o results/figure8"
#
# Each shard runs a deterministic slice of the runs (job j belongs to shard
# j mod N) and writes only its own directory; every run's random stream
# depends on (seed, curve, run index) only, so the merged results are
# identical to a single-machine run. Each shard also solves the auxiliary
# tasks (about 30 s each, deterministic), so shards need no communication.
# The logs get a plain progress line every 5 s (ATX_PROGRESS_INTERVAL sets
# the interval); an array task run again continues its shard's directory
# (each shard records shard.json, and merge checks that none is missing).
#SBATCH --job-name=figure8
#SBATCH --array=0-15
#SBATCH --cpus-per-task=4
#SBATCH --mem=2G
#SBATCH --time=00:30:00
#SBATCH --output=results/logs/figure8-%a.out

set -euo pipefail
shards=${SLURM_ARRAY_TASK_COUNT:-16}
mkdir -p results/shards results/logs
exec ./target/release/atx figure8 \
    --shard "${SLURM_ARRAY_TASK_ID}/${shards}" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" \
    -o "results/shards/${SLURM_ARRAY_TASK_ID}"
