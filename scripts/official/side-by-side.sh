#!/usr/bin/env bash
# Learning curves of the authors' DAC and SAC (github.com/naumix/
# Decoupled-Actor-Critic, train_parallel.py, through run.sh beside this
# script) or BRO (github.com/naumix/BiggerRegularizedOptimistic) and of this
# project's `dac+released`, `sac` or `bro+bro-fast`, at one budget,
# on the same tasks and seeds, then one aggregate of both sides with RLiable
# intervals and one figure per task (`dac aggregate --beside`).
#
#   scripts/official/side-by-side.sh --official-dir DIR --out ROOT
#       [--tasks cheetah-run,walker-walk] [--seeds 3] [--steps 10000]
#       [--start-training 2000] [--eval-every 1000] [--eval-episodes 5]
#       [--replay-ratio 3] [--algos DAC,SAC] [--cpus 0,1] [--venv DIR]
#       [--dac PATH]
#
# --official-dir is the DAC checkout for DAC and SAC, the BRO checkout for
# BRO (so BRO runs on its own invocation). Steps are agent steps: DAC and
# SAC act at action repeat 2 on both sides (10,000 agent steps are 20,000
# environment steps), BRO at 1. SR-DAC is DAC at --replay-ratio 15 (the
# released script's own ratio); BRO (Fast) is BRO at --replay-ratio 2.
# Both sides get the same budget: steps,
# uniform-random steps (the official --start_training; updates from that
# step on), replay ratio, evaluation schedule and episodes. Every run is
# one process pinned to one core of --cpus, one run per core at a time.
#
# ROOT then holds official/<ALGO>-<task>-s<seed>/ (run.sh's folders),
# ours/<arm>/<task>/seed<seed>/ (this project's run directories),
# official-runs/ (to_runs.py's run directories) and aggregate/ (curves.csv,
# scores.csv, aggregate.csv, the PNGs). A run already complete is kept, so
# the script can be run again after an interruption, or with more seeds.
set -euo pipefail
die() { echo "side-by-side.sh: $*" >&2; exit 2; }
HERE="$(cd "$(dirname "$0")" && pwd)"
REPO="$(cd "$HERE/../.." && pwd)"
OFFICIAL= ROOT= TASKS=cheetah-run,walker-walk SEEDS=3 STEPS=10000 START=2000 EVAL=1000 EPIS=5
RR=3 ALGOS=DAC,SAC CPUS=0,1 VENV=/tmp/official-venv DAC="$REPO/target/release/dac"
while [ $# -gt 0 ]; do
  case "$1" in
    --official-dir) OFFICIAL="$2"; shift 2 ;;
    --out) ROOT="$2"; shift 2 ;;
    --tasks) TASKS="$2"; shift 2 ;;
    --seeds) SEEDS="$2"; shift 2 ;;
    --steps) STEPS="$2"; shift 2 ;;
    --start-training) START="$2"; shift 2 ;;
    --eval-every) EVAL="$2"; shift 2 ;;
    --eval-episodes) EPIS="$2"; shift 2 ;;
    --replay-ratio) RR="$2"; shift 2 ;;
    --algos) ALGOS="$2"; shift 2 ;;
    --cpus) CPUS="$2"; shift 2 ;;
    --venv) VENV="$2"; shift 2 ;;
    --dac) DAC="$2"; shift 2 ;;
    *) die "unknown option $1 (see the header of this script)" ;;
  esac
done
[ -n "$OFFICIAL" ] && [ -n "$ROOT" ] || die "--official-dir and --out are required"
[ -x "$DAC" ] || die "no dac binary at $DAC: cargo build --release -p dac-cli, or pass --dac"
for v in "$SEEDS" "$STEPS" "$START" "$EVAL" "$EPIS" "$RR"; do
  [[ "$v" =~ ^[1-9][0-9]*$ ]] || die "$v is not a positive whole number"
done
IFS=, read -ra TASK_LIST <<<"$TASKS"
IFS=, read -ra ALGO_LIST <<<"$ALGOS"
IFS=, read -ra CPU_LIST <<<"$CPUS"
for a in "${ALGO_LIST[@]}"; do
  case "$a" in DAC|SAC|BRO) ;; *) die "--algos: $a is not DAC, SAC or BRO" ;; esac
done
case ",$ALGOS," in *,BRO,*) [ "$ALGOS" = BRO ] || die "--algos: BRO runs alone (its own --official-dir)" ;; esac
mkdir -p "$ROOT/claims"; ROOT="$(cd "$ROOT" && pwd)"

# This project's arm of each official algorithm: DAC's train_parallel.py is
# the `released` preset (docs/cli.md); its SAC is `sac`'s defaults; BRO's
# train_parallel.py at updates_per_step 2 is `bro-fast` (its single reset).
ours_preset() { case "$1" in DAC) echo released ;; BRO) echo bro-fast ;; esac; }
ours_flags() { case "$1" in SAC) echo "--algo sac" ;; *) echo "--preset $(ours_preset "$1")" ;; esac; }
ours_arm() { case "$1" in DAC) echo "dac+released" ;; SAC) echo "sac" ;; BRO) echo "bro+bro-fast" ;; esac; }
official_done() { grep -qs '"exit_status": 0' "$1/official.json"; }
ours_done() { grep -qs '"complete": true' "$1/summary.json"; }

# One job per line: side algo task seed. Seed by seed, each official run
# beside this project's, so that a run cut short leaves whole pairs.
JOBS=()
for ((s = 0; s < SEEDS; s++)); do
  for t in "${TASK_LIST[@]}"; do
    for a in "${ALGO_LIST[@]}"; do
      for side in official ours; do JOBS+=("$side $a $t $s"); done
    done
  done
done

run_job() {  # side algo task seed cpu
  local side=$1 a=$2 t=$3 s=$4 cpu=$5
  if [ "$side" = official ]; then
    local out="$ROOT/official/$a-$t-s$s"
    official_done "$out" && return 0
    rm -rf "$out"
    "$HERE/run.sh" --official-dir "$OFFICIAL" --venv "$VENV" --algo "$a" --out "$out" \
      --task "$t" --seed "$s" --max-steps "$STEPS" --start-training "$START" \
      --eval-interval "$EVAL" --eval-episodes "$EPIS" --updates-per-step "$RR" --cpus "$cpu"
  else
    local dir="$ROOT/ours/$(ours_arm "$a")/$t/seed$s"
    ours_done "$dir" && return 0
    rm -rf "$dir"
    # shellcheck disable=SC2046
    taskset -c "$cpu" "$DAC" train $(ours_flags "$a") --task "$t" --seed "$s" \
      --steps "$STEPS" --initial-steps "$START" --replay-ratio "$RR" --eval-every "$EVAL" \
      --eval-episodes "$EPIS" --threads 1 --plain --run-dir "$dir" >"$ROOT/claims/$side-$a-$t-s$s.log" 2>&1
  fi
}

worker() {  # cpu: claims jobs (mkdir is atomic) until none is left
  local cpu=$1 j name
  for j in "${JOBS[@]}"; do
    name="${j// /-}"
    mkdir "$ROOT/claims/$name" 2>/dev/null || continue
    echo "$(date +%T) cpu $cpu: $j"
    # shellcheck disable=SC2086
    run_job $j "$cpu" || echo "$(date +%T) cpu $cpu: $j failed (exit $?)"
  done
}

rm -rf "$ROOT/claims"; mkdir -p "$ROOT/claims"
for c in "${CPU_LIST[@]}"; do worker "$c" & done
wait

# Both sides into one aggregate: the official runs as `<arm> (official)`.
rm -rf "$ROOT/official-runs"
for a in "${ALGO_LIST[@]}"; do
  preset=(); [ -n "$(ours_preset "$a")" ] && preset=(--preset "$(ours_preset "$a")")
  outs=("$ROOT"/official/"$a"-*)
  [ -e "${outs[0]}" ] && python3 "$HERE/to_runs.py" --root "$ROOT/official-runs" "${preset[@]}" "${outs[@]}"
done
"$DAC" aggregate "$ROOT/ours" --beside "official=$ROOT/official-runs" --plot --out "$ROOT/aggregate"
