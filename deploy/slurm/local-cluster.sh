#!/usr/bin/env bash
# Runs deploy/slurm/figure8.sbatch on a real one-node Slurm cluster on this
# machine and checks that the merged shards are byte-identical to a
# single-machine run of the same configuration.
#
#   sudo deploy/slurm/local-cluster.sh            # root: it installs packages
#
# Steps: install Debian's slurm-wlm and munge (skipped when installed);
# write a munge key and a slurm.conf for one node on localhost (the
# machine's CPUs and memory from `slurmd -C`; proctrack/linuxproc and
# task/none, so no cgroups are needed, e.g. in a container) into a fresh
# scratch directory; start munged, slurmctld and slurmd from it (their own
# socket, ports, state and logs: nothing system-wide is configured or
# started); wait for the node to be idle; build atx; submit figure8.sbatch
# as an array of ATX_SLURM_SHARDS shards and the merge as a job depending on
# it; wait for both; run the same configuration without shards; `diff -r`
# the two results directories. Then it stops the daemons it started.
# Exits non-zero on any failure, after printing the job logs and the
# daemons' log tails.
#
# Environment (defaults in brackets):
#   ATX_SLURM_SHARDS   array size, at least 3 [3]
#   ATX_SLURM_ARGS     options for `atx figure8` in both runs, split at
#                      spaces [--quick]
#   ATX_SLURM_SWEEP_ARGS options for `atx sweep` in both sweeps, split at
#                      spaces [--quick, a 2 x 2 grid over rtp.phi and
#                      learner.tile_width, auxiliary tasks solved exactly]
#   ATX_SLURM_TIMEOUT  seconds to wait for the jobs [900]
#   ATX_SLURM_PORT     slurmctld's port; slurmd uses the next one [6817]
#   ATX_SLURM_KEEP     1 keeps the scratch directory after a success [0]
set -euo pipefail

repo=$(cd "$(dirname "$0")/../.." && pwd)
shards=${ATX_SLURM_SHARDS:-3}
read -r -a atx_args <<<"${ATX_SLURM_ARGS:---quick}"
timeout=${ATX_SLURM_TIMEOUT:-900}
port=${ATX_SLURM_PORT:-6817}
node="atx-node"
unset ATX_SHARDS # the jobs get it only where the script says so

t0=$EPOCHREALTIME
phase_start=$t0
say() { printf 'local-cluster: %s\n' "$*"; }
die() {
    printf 'local-cluster: FAILED: %s\n' "$*" >&2
    exit 1
}
# "<phase> took X s", wall time since the previous phase ended.
phase_done() {
    local now=$EPOCHREALTIME
    say "$(awk -v a="$phase_start" -v b="$now" -v p="$1" 'BEGIN { printf "%s took %.1f s", p, b - a }')"
    phase_start=$now
}

[[ $shards =~ ^[0-9]+$ && $shards -ge 3 ]] || die "ATX_SLURM_SHARDS must be an integer >= 3, got '$shards'"
[[ $timeout =~ ^[0-9]+$ ]] || die "ATX_SLURM_TIMEOUT must be a number of seconds, got '$timeout'"
[[ $port =~ ^[0-9]+$ ]] || die "ATX_SLURM_PORT must be a port number, got '$port'"
[[ $(id -u) == 0 ]] || die "run as root (it installs packages and runs the Slurm daemons as root)"

# --- 1. Packages ------------------------------------------------------------
installed() { [[ $(dpkg-query -W -f='${db:Status-Status}' "$1" 2>/dev/null) == installed ]]; }
missing=()
for pkg in slurm-wlm munge; do
    installed "$pkg" || missing+=("$pkg")
done
if ((${#missing[@]})); then
    say "installing ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    # The packages' scripts would start the system's munge, slurmctld and
    # slurmd (which fail without a configuration, failing the install):
    # unless a policy-rc.d already says so, one forbids starting services
    # for the duration of the install.
    policy=/usr/sbin/policy-rc.d
    own_policy=
    if [[ ! -e $policy ]]; then
        printf '#!/bin/sh\n# deploy/slurm/local-cluster.sh: no services during its install\nexit 101\n' >"$policy"
        chmod 0755 "$policy"
        own_policy=$policy
        trap 'rm -f "$own_policy"' EXIT
    fi
    status=0
    { apt-get update -qq && apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null; } || status=$?
    if [[ -n $own_policy ]]; then
        rm -f "$own_policy"
        trap - EXIT
    fi
    ((status == 0)) || die "apt-get failed (exit $status) installing ${missing[*]}"
else
    say "slurm-wlm and munge are installed"
fi
phase_done "package install"

# --- 2. Configuration ---------------------------------------------------------
# munged checks that no directory on the path of its key and socket is
# writable by others, so the scratch directory is under /var/lib rather
# than /tmp.
mkdir -p /var/lib/atx-slurm
chmod 0755 /var/lib/atx-slurm
scratch=$(mktemp -d /var/lib/atx-slurm/run.XXXXXX)
chmod 0755 "$scratch"
mkdir -p "$scratch"/{munge,ctld,slurmd,log,run,work}

pids=()
daemons=()
cleanup() {
    local status=$?
    trap - EXIT
    local i
    # Jobs still queued or running (after a failure or a timeout) are
    # cancelled first: their processes are not the daemons' children and
    # would outlive them. The cluster is this script's own, so all its jobs
    # are.
    if [[ -n ${SLURM_CONF:-} ]] && [[ -n $(squeue -h -o %i 2>/dev/null) ]]; then
        scancel --partition=local 2>/dev/null || true
        for _ in $(seq 30); do
            [[ -z $(squeue -h -o %i 2>/dev/null) ]] && break
            sleep 1
        done
        say "cancelled the jobs left in the queue"
    fi
    for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
        if kill -0 "${pids[i]}" 2>/dev/null; then
            kill "${pids[i]}" 2>/dev/null || true
            # Give it 10 s to exit cleanly before SIGKILL.
            for _ in $(seq 100); do
                kill -0 "${pids[i]}" 2>/dev/null || break
                sleep 0.1
            done
            kill -9 "${pids[i]}" 2>/dev/null || true
        fi
        wait "${pids[i]}" 2>/dev/null || true
    done
    ((${#daemons[@]})) && say "stopped ${daemons[*]}"
    if [[ $status == 0 && ${ATX_SLURM_KEEP:-0} != 1 ]]; then
        rm -rf "$scratch"
    else
        say "scratch directory kept: $scratch"
    fi
    exit "$status"
}
trap cleanup EXIT
# Prints the daemons' log tails and fails.
fail_with_logs() {
    local d f
    for d in munged slurmctld slurmd; do
        # A daemon's own log, or its stderr (all there is when it stopped
        # before opening the log).
        f=$scratch/log/$d.log
        [[ -s $f ]] || f=$scratch/log/$d.stderr
        [[ -s $f ]] || continue
        printf '\n==> %s (last 30 lines) <==\n' "$f" >&2
        tail -n 30 "$f" >&2
    done
    die "$@"
}

if command -v mungekey >/dev/null; then
    mungekey --create --keyfile="$scratch/munge/munge.key"
else
    dd if=/dev/urandom of="$scratch/munge/munge.key" bs=1024 count=1 status=none
fi
chmod 0400 "$scratch/munge/munge.key"
socket=$scratch/munge/munge.socket

# The node as slurmd sees it: CPUs, sockets, cores, threads, memory.
hw=$(slurmd -C | head -n 1 | sed -E 's/^NodeName=[^ ]+ //; s/ UpTime=.*//')
[[ $hw == *CPUs=* && $hw == *RealMemory=* ]] || die "unexpected 'slurmd -C' output: $hw"
host=$(hostname -s)
conf=$scratch/slurm.conf
cat >"$conf" <<EOF
# Written by deploy/slurm/local-cluster.sh: one node on localhost.
ClusterName=atx-local
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
StateSaveLocation=$scratch/ctld
SlurmdSpoolDir=$scratch/slurmd
SlurmctldPidFile=$scratch/run/slurmctld.pid
SlurmdPidFile=$scratch/run/slurmd.pid
SlurmctldLogFile=$scratch/log/slurmctld.log
SlurmdLogFile=$scratch/log/slurmd.log
# No cgroups: these work in containers.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
MailProg=/bin/true
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
# Finished jobs stay visible to scontrol (their states and exit codes).
MinJobAge=3600
# A dependent job whose dependency failed is cancelled, not left pending.
DependencyParameters=kill_invalid_depend
NodeName=$node NodeAddr=127.0.0.1 NodeHostname=$host $hw State=UNKNOWN
PartitionName=local Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$conf
say "scratch directory $scratch; node: $hw"

# --- 3. Daemons ----------------------------------------------------------------
for p in "$port" "$((port + 1))"; do
    if (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then
        die "port $p is in use (a Slurm already running?); choose others with ATX_SLURM_PORT"
    fi
done
# In the foreground munged logs to stderr.
munged --foreground --force --socket="$socket" \
    --key-file="$scratch/munge/munge.key" \
    --pid-file="$scratch/run/munged.pid" \
    --seed-file="$scratch/munge/munged.seed" \
    >"$scratch/log/munged.stderr" 2>&1 &
pids+=($!)
daemons+=(munged)
for _ in $(seq 100); do
    munge -n -S "$socket" 2>/dev/null | unmunge -S "$socket" >/dev/null 2>&1 && break
    kill -0 "${pids[-1]}" 2>/dev/null || fail_with_logs "munged exited"
    sleep 0.1
done
munge -n -S "$socket" | unmunge -S "$socket" >/dev/null || fail_with_logs "munge does not answer on $socket"

slurmctld -D -f "$conf" >"$scratch/log/slurmctld.stderr" 2>&1 &
pids+=($!)
daemons+=(slurmctld)
slurmd -D -f "$conf" -N "$node" >"$scratch/log/slurmd.stderr" 2>&1 &
pids+=($!)
daemons+=(slurmd)
state=
for _ in $(seq 300); do
    state=$(sinfo -h -N -n "$node" -o %T 2>/dev/null || true)
    [[ $state == idle ]] && break
    kill -0 "${pids[1]}" 2>/dev/null || fail_with_logs "slurmctld exited"
    kill -0 "${pids[2]}" 2>/dev/null || fail_with_logs "slurmd exited"
    sleep 0.2
done
[[ $state == idle ]] || fail_with_logs "node $node not idle after 60 s (state '${state}')"
say "cluster up: $(sinfo -h -o '%P %a %D %T %c CPUs %m MB')"
phase_done "cluster start"

# --- 4. atx ------------------------------------------------------------------------
export CARGO_BUILD_JOBS=${CARGO_BUILD_JOBS:-1}
(cd "$repo" && cargo build --release -q -p atx)
atx=$repo/target/release/atx
phase_done "cargo build --release -p atx"

# --- 5. The array, and the merge depending on it ------------------------------
work=$scratch/work
# Id, array task, state and exit code of job $1 (one line per array task).
job_states() {
    scontrol -o show job "$1" | awk '{
        delete f
        for (i = 1; i <= NF; i++) {
            eq = index($i, "=")
            if (eq) f[substr($i, 1, eq - 1)] = substr($i, eq + 1)
        }
        task = ("ArrayTaskId" in f) ? f["ArrayTaskId"] : "-"
        print "JobId=" f["JobId"], "ArrayTaskId=" task, "JobState=" f["JobState"], "ExitCode=" f["ExitCode"]
    }'
}
# Waits until job $1 (all its tasks) has left the queue.
wait_for() {
    local deadline=$((SECONDS + timeout))
    while [[ -n $(squeue -h -j "$1" -o %i 2>/dev/null) ]]; do
        if ((SECONDS >= deadline)); then
            print_job_logs
            fail_with_logs "job $1 still queued after ${timeout} s: $(printf '\n%s' "$(squeue -j "$1" 2>&1)")"
        fi
        sleep 1
    done
}
print_job_logs() {
    local f
    for f in "$work"/results/logs/*; do
        [[ -e $f ]] || continue
        printf '\n==> %s <==\n' "$f" >&2
        cat "$f" >&2
    done
}
# Fails unless every task of job $1 completed with exit code 0.
check_completed() {
    local states
    states=$(job_states "$1")
    if grep -v 'JobState=COMPLETED ExitCode=0:0' <<<"$states" | grep -q .; then
        print_job_logs
        fail_with_logs "job $1 did not complete: $(printf '\n%s' "$states")"
    fi
}

# Submits sbatch file $1 as an array over the shards given by $2 (like
# 0-2), with the options for atx after them; prints the job id. The local
# node may have fewer CPUs than the file asks for, so each task asks for
# one. Extra environment for the job comes in $job_env (like ",ATX_SHARDS=3").
job_env=
submit_array() {
    local file=$1 tasks=$2
    shift 2
    sbatch --parsable --chdir="$work" --array="$tasks" \
        --cpus-per-task=1 --mem=1G --time=00:20:00 \
        --export="ALL,ATX=$atx$job_env" "$repo/$file" "$@"
}
# Runs sbatch file $1 as an array of $shards shards (options for atx after
# the first three arguments) and the merge command $3 as a job depending on
# it, as the sbatch file's usage says; waits for both and fails unless all
# completed. $2 names them in the output.
array_then_merge() {
    local file=$1 name=$2 merge_command=$3 array merge
    shift 3
    # Slurm opens each job's --output file before the job starts: the log
    # directory must exist at submit time.
    mkdir -p "$work/results/logs"
    array=$(submit_array "$file" "0-$((shards - 1))" "$@")
    merge=$(sbatch --parsable --chdir="$work" --dependency="afterok:$array" \
        --cpus-per-task=1 --mem=1G --time=00:10:00 --job-name="$name-merge" \
        --output="results/logs/$name-merge-%j.out" --wrap "$merge_command")
    say "submitted $name: array job $array ($file $*, $shards shards) and merge job $merge"
    wait_for "$array"
    check_completed "$array"
    wait_for "$merge"
    check_completed "$merge"
    say "$name: $(job_states "$array" | grep -c 'JobState=COMPLETED ExitCode=0:0') array tasks and the merge completed"
}

array_then_merge deploy/slurm/figure8.sbatch figure8 \
    "'$atx' merge results/shards/* -o results/figure8" "${atx_args[@]}"
phase_done "Slurm jobs (array + merge)"

# Running one shard again (as after a node failure) needs the split named,
# and continues the shard's directory without changing it.
cp -a "$work/results/shards/1" "$scratch/shard-1-before"
job=$(submit_array deploy/slurm/figure8.sbatch 1 "${atx_args[@]}")
wait_for "$job"
state=$(job_states "$job")
if [[ $state != *"JobState=FAILED ExitCode=2:0"* ]] ||
    ! grep -q "set ATX_SHARDS=N" "$work"/results/logs/figure8-"${job}"_1.out; then
    print_job_logs
    fail_with_logs "--array=1 without ATX_SHARDS should fail, naming ATX_SHARDS: $state"
fi
job_env=",ATX_SHARDS=$shards"
job=$(submit_array deploy/slurm/figure8.sbatch 1 "${atx_args[@]}")
job_env=
wait_for "$job"
check_completed "$job"
diff -r "$scratch/shard-1-before" "$work/results/shards/1" ||
    die "running shard 1 again changed its directory (above)"
say "shard 1 run again: refused without ATX_SHARDS; with ATX_SHARDS=$shards it completed and left its directory unchanged"
phase_done "one shard again"

# --- 5b. A sweep array: shards of the cells into one directory, then the summary
read -r -a sweep_args <<<"${ATX_SLURM_SWEEP_ARGS:---quick --grid rtp.phi=0.1,0.2 --grid learner.tile_width=0.05,0.08 --set auxiliary_solver.solver=\"exact\"}"
array_then_merge deploy/slurm/sweep.sbatch sweep \
    "'$atx' -q sweep $(printf "'%s' " "${sweep_args[@]}")-o results/sweep" "${sweep_args[@]}"
phase_done "Slurm sweep (array + summary)"

# --- 6. The same configuration on one machine ---------------------------------
(cd "$work" && "$atx" figure8 -q "${atx_args[@]}" -o single) || fail_with_logs "single-machine run failed"
(cd "$work" && "$atx" -q sweep "${sweep_args[@]}" -o single-sweep) || fail_with_logs "single-machine sweep failed"
phase_done "single-machine runs"

# --- 7. Byte-identical? -----------------------------------------------------------
if ! diff -r "$work/results/figure8" "$work/single"; then
    die "the merged shards differ from the single-machine run (above)"
fi
files=$(find "$work/single" -type f | wc -l)
say "identical: merged results of $shards Slurm shards = single-machine run ($files files, diff -r, nothing excluded)"
# The sweep: every cell directory and the heat maps. SUMMARY.md,
# summary.json and timings/ hold measured wall times, which differ.
for part in cells heatmap.png heatmap.svg sweep.toml; do
    diff -r "$work/results/sweep/$part" "$work/single-sweep/$part" ||
        die "the sweep's $part from $shards Slurm shards differs from the single-machine sweep (above)"
done
cells=$(find "$work/single-sweep/cells" -type f | wc -l)
say "identical: the sweep from $shards Slurm shards = single-machine sweep ($cells files in cells/, heat maps, sweep.toml; only the timing files differ)"
say "$(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN { printf "total %.1f s wall", b - a }')"
