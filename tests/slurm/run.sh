#!/usr/bin/env bash
# A real Slurm test. A one-node cluster on this machine runs a bodyscan training set as a 4-task job array
# (tests/slurm/generate.sbatch). The shards must pass `bodyscan dataset verify` and match a single process's
# run byte for byte, manifest.json included. Run it as root on Debian 12; CI calls it as
#
#   bash tests/slurm/run.sh BODYSCAN_BIN SPEC [SAMPLES]
#
# If slurmctld is missing it installs slurm-wlm and munge with apt-get, and those packages stay. It creates
# /etc/munge/munge.key if there is none and starts munged if none answers. slurm.conf goes in a folder of
# its own, read through SLURM_CONF, so /etc/slurm is left alone; slurmctld and slurmd get ports of their
# own. At exit, whether the test passed or failed, it stops what it started and removes what it created.
# The folder has a fixed name, so a run that was killed before it could clean up is cleaned up by the next.
# BODYSCAN_SLURM_TIMEOUT_S (default 1800) limits how long the job array may run.
set -euo pipefail
start_s=$SECONDS

if (($# < 2 || $# > 3)); then
  echo "usage: $0 BODYSCAN_BIN SPEC [SAMPLES]" >&2
  exit 2
fi
if (($(id -u) != 0)); then
  echo "$0: run as root (it installs packages and starts munged, slurmctld and slurmd)" >&2
  exit 2
fi
# The job runs in slurmd's working folder, not this one, so it needs absolute paths.
bin=$(command -v "$1") || { echo "$0: no program $1" >&2; exit 2; }
bin=$(realpath "$bin")
spec=$(realpath "$2")
[[ -f $spec ]] || { echo "$0: no spec file $2" >&2; exit 2; }
samples=${3:-}
here=$(cd "$(dirname "$0")" && pwd)
timeout_s=${BODYSCAN_SLURM_TIMEOUT_S:-1800}
tasks=4

work=${TMPDIR:-/tmp}/bodyscan-slurm-test
conf=$work/etc/slurm.conf
owned=$work/owned # one file per thing outside $work that this run created or started
sharded=$work/sharded
single=$work/single

# Every process this test's cluster runs (daemons, slurmstepd, job scripts, bodyscan) has SLURM_CONF=$conf
# in the environment it started with; no other process on the machine does.
cluster_pids() {
  local p
  for p in /proc/[0-9]*; do
    p=${p#/proc/}
    [[ $p != "$$" ]] && grep -qzxF "SLURM_CONF=$conf" "/proc/$p/environ" 2>/dev/null && echo "$p"
  done
  return 0
}

# Ends the processes given by pid with SIGTERM, then SIGKILL after 15 s. slurmstepd ignores SIGTERM, and with
# no slurmd to report to it outlives its job: it gets SIGKILL as soon as it is all that is left.
stop_pids() {
  (($#)) || return 0
  kill -TERM "$@" 2>/dev/null
  local i p alive others
  for ((i = 0; i < 30; i++)); do
    alive=() others=0
    for p in "$@"; do
      [[ -e /proc/$p ]] || continue
      alive+=("$p")
      [[ $(cat "/proc/$p/comm" 2>/dev/null) == slurmstepd ]] || others=$((others + 1))
    done
    ((${#alive[@]})) || return 0
    if ((others == 0)); then
      kill -KILL "${alive[@]}" 2>/dev/null
      return 0
    fi
    sleep 0.5
  done
  echo "still running after 15 s, killed: ${alive[*]}"
  kill -KILL "${alive[@]}" 2>/dev/null
  return 0
}

# Stops the cluster and puts back what this run (or a killed earlier one) changed outside $work.
cleanup() {
  set +e
  # shellcheck disable=SC2046 # one word per pid
  stop_pids $(cluster_pids)
  if [[ -f $owned/munged ]]; then
    local pid
    pid=$(cat "$owned/munged")
    [[ $(cat "/proc/$pid/comm" 2>/dev/null) == munged ]] && stop_pids "$pid"
  fi
  [[ -f $owned/munge.key ]] && rm -f /etc/munge/munge.key
  [[ -f $owned/run-munge ]] && rm -rf /run/munge
  [[ -f $owned/policy-rc.d ]] && rm -f /usr/sbin/policy-rc.d
  rm -rf "$work"
  return 0
}

munge_answers() { munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; }

show_logs() {
  local f
  for f in "$work"/log/*.log "$work"/munge/munged.log; do
    [[ -f $f ]] || continue
    echo "-- $f (last 40 lines)"
    tail -n 40 "$f"
  done
}

fail() {
  echo "FAILED: $*"
  exit 1
}

if [[ -e $work || -n $(cluster_pids) ]]; then
  echo "== a previous run's daemons and files: stopped and removed"
  cleanup
fi
finish() {
  local status=$?
  echo "== stop the cluster, clean up"
  cleanup
  if ((status == 0)); then
    echo "== ok ($((SECONDS - start_s)) s in all)"
  else
    echo "== failed, exit status $status ($((SECONDS - start_s)) s in all)"
  fi
}
trap finish EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
trap 'exit 129' HUP
mkdir -p "$owned" "$work"/{etc,state,spool,log}

echo "== slurm-wlm and munge"
if ! command -v slurmctld >/dev/null; then
  # Debian's postinst scripts start each daemon they install; slurmd and slurmctld cannot start with no
  # slurm.conf, and that fails the install. policy-rc.d exit 101 tells them to start nothing.
  if [[ ! -e /usr/sbin/policy-rc.d ]]; then
    printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d
    chmod 755 /usr/sbin/policy-rc.d
    touch "$owned/policy-rc.d"
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq -o Dpkg::Use-Pty=0 --no-install-recommends slurm-wlm munge
  if [[ -f $owned/policy-rc.d ]]; then
    rm -f /usr/sbin/policy-rc.d "$owned/policy-rc.d"
  fi
fi
slurmctld -V

echo "== munge"
# Debian's munged runs as the user munge and refuses a key that is not its own or that others can read.
key=/etc/munge/munge.key
if [[ ! -e $key ]]; then
  touch "$owned/munge.key"
  runuser -u munge -- mungekey --create --keyfile="$key"
  chmod 0400 "$key"
  echo "created $key"
fi
if munge_answers; then
  echo "munged is running already"
else
  # /run/munge (socket and pid file) is made by the init script or systemd's tmpfiles, neither of which ran.
  if [[ ! -d /run/munge ]]; then
    touch "$owned/run-munge"
    install -d -o munge -g munge -m 0755 /run/munge
  fi
  # Its log and random seed go in $work, not /var/log/munge and /var/lib/munge, so nothing is left behind.
  install -d -o munge -g munge -m 0700 "$work/munge"
  env -u SLURM_CONF runuser -u munge -- /usr/sbin/munged \
    --log-file="$work/munge/munged.log" --seed-file="$work/munge/munged.seed"
  cp /run/munge/munged.pid "$owned/munged"
  for ((i = 0; i < 20; i++)); do
    munge_answers && break
    sleep 0.5
  done
  munge_answers || { show_logs; fail "munged started but does not answer"; }
  echo "munged started, pid $(cat "$owned/munged")"
fi

echo "== slurm.conf ($conf)"
host=$(hostname -s)
cpus=$(nproc)
memory_mib=$(free -m | awk '/^Mem:/ { print $2 }')
# slurmctld and slurmd each find their own line by `hostname -s`; the addresses in brackets and NodeAddr
# mean that name need not resolve. Ports 16817/16818, not Slurm's 6817/6818, keep clear of any other
# cluster on the machine. config_overrides: the node is what this file says, whatever slurmd measures.
cat >"$conf" <<EOF
ClusterName=bodyscan-ci
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
MailProg=/bin/true
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SlurmdParameters=config_overrides
ReturnToService=2
MinJobAge=3600
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$memory_mib State=UNKNOWN
PartitionName=ci Default=YES Nodes=ALL State=UP MaxTime=INFINITE
EOF
cat "$conf"
export SLURM_CONF=$conf

echo "== slurmctld and slurmd"
slurmctld || { show_logs; fail "slurmctld did not start"; }
slurmd || { show_logs; fail "slurmd did not start"; }
started_s=$SECONDS
last=""
while :; do
  state=$(sinfo -h -n "$host" -o %T 2>/dev/null || true)
  [[ $state != "$last" ]] && echo "node $host: ${state:-(no answer yet)}"
  last=$state
  [[ $state == idle ]] && break
  for daemon in slurmctld slurmd; do
    pid=$(cat "$work/$daemon.pid" 2>/dev/null || true)
    if [[ -z $pid ]]; then
      ((SECONDS - started_s < 10)) || { show_logs; fail "$daemon wrote no pid file in 10 s"; }
    elif [[ ! -e /proc/$pid ]]; then
      show_logs
      fail "$daemon (pid $pid) has stopped"
    fi
  done
  ((SECONDS - started_s < 60)) || { show_logs; fail "node $host not idle after 60 s (state: ${state:-none})"; }
  sleep 1
done

echo "== job array: $tasks tasks of tests/slurm/generate.sbatch"
options=()
[[ -n $samples ]] && options=(--samples "$samples")
jobid=$(sbatch --parsable --array=0-$((tasks - 1)) --time=$((timeout_s / 60 + 1)) --chdir="$work" \
  --output="$work/log/generate-%A_%a.out" "$here/generate.sbatch" "$bin" "$spec" "$sharded" "${options[@]}")
submitted_s=$SECONDS
echo "job $jobid"
# "TASK STATE EXIT_CODE" per array task, or per group of pending ones ("2-3 PENDING 0:0").
array_tasks() {
  scontrol -o show job "$jobid" |
    sed -n 's/.* ArrayTaskId=\([^ ]*\) .* JobState=\([^ ]*\) .* ExitCode=\([^ ]*\) .*/\1 \2 \3/p' | sort -n
}
last=""
while :; do
  now=$(array_tasks) || { show_logs; fail "scontrol cannot show job $jobid"; }
  if [[ $now != "$last" ]]; then
    echo "$((SECONDS - submitted_s)) s: $(awk '{ printf "%s%s %s", (NR > 1 ? ", " : ""), $1, $2 }' <<<"$now")"
  fi
  last=$now
  grep -qE ' (PENDING|CONFIGURING|RUNNING|COMPLETING|SUSPENDED|REQUEUED|RESIZING) ' <<<"$now" || break
  if ((SECONDS - submitted_s > timeout_s)); then
    squeue
    show_logs
    fail "job $jobid not done after $timeout_s s"
  fi
  sleep 1
done
for ((i = 0; i < tasks; i++)); do
  echo "-- task $i: $(awk -v i="$i" '$1 == i { print $2 ", exit code " $3 }' <<<"$now")"
  cat "$work/log/generate-${jobid}_$i.out" 2>/dev/null || echo "(no log)"
done
[[ $(awk '$2 == "COMPLETED" && $3 == "0:0"' <<<"$now" | wc -l) == "$tasks" ]] ||
  fail "not every task of job $jobid completed with exit code 0"

echo "== dataset verify"
"$bin" dataset verify "$sharded" || fail "bodyscan dataset verify $sharded: exit status $?"

echo "== one process"
"$bin" generate "$spec" -o "$single" "${options[@]}" --quiet ||
  fail "bodyscan generate (one process): exit status $?"

echo "== job array = one process, byte for byte"
files() { (cd "$1" && find . -mindepth 1 -printf '%P\n' | LC_ALL=C sort); }
diff -u <(files "$single") <(files "$sharded") ||
  fail "the two runs wrote different files (-: one process, +: job array)"
shopt -s nullglob
shards=("$single"/shard-*.mcap)
((${#shards[@]})) || fail "no shard-*.mcap written"
[[ -f $single/manifest.json ]] || fail "no manifest.json written"
compared=0
for f in "$single"/shard-*.mcap "$single"/shard-*.json "$single"/manifest.json; do
  cmp "$f" "$sharded/${f##*/}" || fail "${f##*/} differs"
  compared=$((compared + 1))
done
echo "$compared files identical: ${#shards[@]} shards, their sidecars, manifest.json"
((${#shards[@]} >= tasks)) || echo "note: only ${#shards[@]} shards for $tasks tasks: some had none to write"
