#!/usr/bin/env bash
# An `atx sweep` on a Slurm cluster: one array task per shard of the cells,
# all writing into one sweep directory on a shared filesystem, then one run
# without --shard that writes the summary (it recomputes nothing).
#
#   cargo build --release -p atx            # once, on a shared filesystem
#   mkdir -p results/logs                   # before sbatch: Slurm opens the
#                                           # --output file before this script runs
#   jid=$(sbatch --parsable deploy/slurm/sweep.sbatch --config experiments/sweep.toml)
#   sbatch --dependency=afterok:$jid --output=results/logs/sweep-summary-%j.out \
#       --wrap "./target/release/atx sweep --config experiments/sweep.toml -o results/sweep"
#
# Arguments after the script name go to `atx sweep` (give every shard and the
# summary run the same ones). Cell j belongs to shard j mod N, N the array's
# size when the array is 0..N-1 (else set ATX_SHARDS=N, as for
# figure8.sbatch); the shipped sweep has 12 cells, so at most 12 shards do
# work. Cells that share auxiliary solutions reuse them only within a shard
# or once another shard has written them, so more shards can mean more
# auxiliary work; the results are the same either way (every cell is
# deterministic). ATX names another binary (default ./target/release/atx).
#SBATCH --job-name=sweep
#SBATCH --array=0-3
#SBATCH --cpus-per-task=4
#SBATCH --mem=2G
#SBATCH --time=01:00:00
#SBATCH --output=results/logs/sweep-%A_%a.out

set -euo pipefail
task=${SLURM_ARRAY_TASK_ID:?"not an array task: submit with sbatch --array=0-(N-1)"}
if [[ -n ${ATX_SHARDS:-} ]]; then
    shards=$ATX_SHARDS
elif [[ ${SLURM_ARRAY_TASK_MIN} == 0 && ${SLURM_ARRAY_TASK_MAX} == $((SLURM_ARRAY_TASK_COUNT - 1)) ]]; then
    shards=$SLURM_ARRAY_TASK_COUNT
else
    echo "sweep.sbatch: the array (${SLURM_ARRAY_TASK_MIN}-${SLURM_ARRAY_TASK_MAX}, ${SLURM_ARRAY_TASK_COUNT} tasks) is not 0..N-1; set ATX_SHARDS=N to name the split" >&2
    exit 2
fi
exec "${ATX:-./target/release/atx}" sweep \
    --shard "${task}/${shards}" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" \
    -o results/sweep \
    "$@"
