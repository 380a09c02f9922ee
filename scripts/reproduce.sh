#!/usr/bin/env bash
# The complete study on a fresh machine: every block, 5 training seeds, every scenario.
#  1. The sweep (train/sweep.py on a local Ray, one CPU per trial): PPO in the paper's channels
#     and in the thrust-only channel, 5 training seeds each, every trial benchmarked on the held-out
#     seeds against the NMPCs of the same channels (the window-only one and the one that plans
#     across the impact); the summary in runs/reproduce/sweep/.
#  2. Seed 0 of each channel set against every baseline: the NMPCs, the default law, zero thrust.
#  3. Robustness: a PPO policy of the paper's robot trained under mismatch and pushes (--scenario
#     robust), and $PAIR_SEEDS seeds of the pair robot's (train/study.py's PAIR_RECIPE); one pair
#     seed selected on the validation seeds (20000 on) by train/select_policy.py's rule; then
#     every scenario of train/scenarios.py on the benchmark's seeds for the learned policies and
#     every baseline of both robots.
#  4. Thrust through the whole gait, two thrusters, PPO under pushes (--scenario hard-pushes),
#     $GAIT_SEEDS seeds, on the nominal, pushes and strong-pushes scenarios beside the window-only
#     policies and the pair robot's full NMPC with its stance guard.
#  5. Distillation: the NMPC that plans across the impact distilled into PPO's network
#     (train/distill.py), $SWEEP_SEEDS seeds, each then fine-tuned with PPO; the expert, the
#     distilled and the fine-tuned policies on the held-out seeds, nominal and under the
#     robustness scenarios (train/distill_study.py).
# Writes runs/reproduce/ and its bundle runs/reproduce/results.json (train/bundle.py collect).
#   TIMESTEPS=600000 SEEDS=50 SWEEP_SEEDS=5 ROBUST_SEEDS=40 PAIR_SEEDS=5 GAIT_SEEDS=5 bash scripts/reproduce.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
TIMESTEPS="${TIMESTEPS:-600000}"
SEEDS="${SEEDS:-50}"
ROBUST_SEEDS="${ROBUST_SEEDS:-40}"
SWEEP_SEEDS="${SWEEP_SEEDS:-5}"
GAIT_SEEDS="${GAIT_SEEDS:-5}"
PAIR_SEEDS="${PAIR_SEEDS:-5}"
OUT="${OUT:-runs/reproduce}"
started="$(date +%s.%N)"
if [[ -e "$OUT" ]] && [[ -n "$(ls -A "$OUT")" ]]; then
    echo "reproduce.sh: $OUT is not empty (move it, or OUT=another/folder)" >&2
    exit 1
fi
mkdir -p "$OUT"
# The last committed run's wall time, for the time left (none before the first).
expected="$("$PYTHON" -c 'import json,sys; print(round(json.load(open(sys.argv[1]))["wall_seconds"]["total"] / 60))' \
    results/reproduce.json 2>/dev/null || true)"
block() {  # block NUMBER TEXT: what it does, the time so far and, from the last run, the time left
    local so_far=$(( ($(date +%s) - ${started%.*}) / 60 ))
    local left=""
    if [[ -n "$expected" ]]; then left=", about $(( expected > so_far ? expected - so_far : 0 )) min left"; fi
    echo "== block $1 of 5 ($so_far min so far$left): $2 =="
    printf '%s\t%s\t%s\n' "$1" "$(date +%s.%N)" "$2" >> "$OUT/blocks.tsv"  # the bundle's time per block
}
echo "== installing: the package and its [sweep] extra =="
PYTHON="$PYTHON" bash scripts/install.sh sweep
block 1 "the sweep: PPO, the paper's channels and thrust only, $SWEEP_SEEDS training seeds each"
"$PYTHON" train/sweep.py --algos ppo --channels full thrust --seeds "$SWEEP_SEEDS" --timesteps "$TIMESTEPS" \
    --eval-seeds "$SEEDS" --eval-gait-steps 20 --baselines nmpc-full nmpc-full-impact nmpc nmpc-impact --out "$OUT/sweep"
for channels in full thrust; do  # seed 0 of each channel set: the policy of blocks 2 and 3 and of train/figures.py
    run="$OUT/sweep/trials/ppo-$channels-residual-nominal_seed0/run"
    mkdir -p "$OUT/$channels"
    cp "$run/final_model.zip" "$run/final_model_vecnormalize.pkl" "$run/run.json" "$OUT/$channels/"
done

block 2 "seed 0 against every baseline: the paper's channels, then thrust only"
"$PYTHON" train/benchmark.py --policies "$OUT/full/final_model.zip" nmpc-full nmpc-full-impact default zero \
    --seeds "$SEEDS" --gait-steps 20 --out "$OUT/full/benchmark"

"$PYTHON" train/benchmark.py --policies "$OUT/thrust/final_model.zip" nmpc nmpc-impact default \
    --seeds "$SEEDS" --gait-steps 20 --out "$OUT/thrust/benchmark"

block 3 "robustness: every scenario, both robots"
pair_gait="thrusters=pair,thrust_phases=gait"
"$PYTHON" train/train.py --algo ppo --scenario robust --timesteps "$TIMESTEPS" --out "$OUT/robust"
# The pair robot's robust policy: residual around the NMPC baseline's stance guard, shielded;
# $PAIR_SEEDS training seeds, two at a time (one core each, as the sweep's trials).
train_pair_seed() {
    # shellcheck disable=SC2046
    RAYON_NUM_THREADS=1 "$PYTHON" train/train.py --algo ppo $("$PYTHON" train/study.py --print-pair-recipe) \
        --seed "$1" --timesteps "$TIMESTEPS" --out "$OUT/robust-gait/seed$1" --no-progress-bar \
        > "$OUT/robust-gait/seed$1.log" 2>&1
}
mkdir -p "$OUT/robust-gait"
robust_gait_policies=()
pids=()
for seed in $(seq 0 $((PAIR_SEEDS - 1))); do
    train_pair_seed "$seed" &
    pids+=("$!")
    robust_gait_policies+=("$OUT/robust-gait/seed$seed/final_model.zip")
    if (( ${#pids[@]} == 2 )) || (( seed == PAIR_SEEDS - 1 )); then
        for pid in "${pids[@]}"; do wait "$pid"; done
        pids=()
    fi
done
tail -n 3 "$OUT/robust-gait/seed"*.log
pair_references=("nmpc:$pair_gait" "nmpc-full:$pair_gait")
echo "-- the pair robot's policy, selected on the validation seeds (20000 on) by train/select_policy.py's rule --"
"$PYTHON" train/benchmark.py --scenario all --seeds "$ROBUST_SEEDS" --seed-base 20000 --gait-steps 20 \
    --out "$OUT/robust-gait/validation" --policies "${pair_references[@]}" "${robust_gait_policies[@]}" \
    > "$OUT/robust-gait/validation.log"
"$PYTHON" train/select_policy.py "$OUT/robust-gait/validation/results.json" --candidates "${robust_gait_policies[@]}" \
    --references "${pair_references[@]}" --copy-to "$OUT/robust-gait/selected"
"$PYTHON" train/benchmark.py --scenario all --seeds "$ROBUST_SEEDS" --gait-steps 20 --out "$OUT/robust/benchmark" \
    --policies zero default nmpc nmpc-full nmpc-full-impact "$OUT/full/final_model.zip" "$OUT/robust/final_model.zip" \
    "${pair_references[@]}" "default:$pair_gait,single_support=guard" "${robust_gait_policies[@]}"
echo "-- every pair-robot seed against the better NMPC, point by point, on the benchmark's seeds (a report, not a choice) --"
"$PYTHON" train/select_policy.py "$OUT/robust/benchmark/results.json" --candidates "${robust_gait_policies[@]}" \
    --references "${pair_references[@]}"

block 4 "thrust through the whole gait, two thrusters: $GAIT_SEEDS training seeds under pushes"
gait_policies=()
for seed in $(seq 0 $((GAIT_SEEDS - 1))); do
    "$PYTHON" train/train.py --algo ppo --action-mode thrust --thrusters pair --thrust-phases gait --scenario hard-pushes \
        --seed "$seed" --timesteps "$TIMESTEPS" --out "$OUT/gait/seed$seed" --no-progress-bar
    gait_policies+=("$OUT/gait/seed$seed/final_model.zip")
done
"$PYTHON" train/benchmark.py --scenario nominal pushes strong-pushes --seeds "$SEEDS" --gait-steps 20 --out "$OUT/gait/benchmark" \
    --policies "${gait_policies[@]}" "nmpc-full:$pair_gait" "$OUT/full/final_model.zip" nmpc-full nmpc default
block 5 "distillation from the across-impact NMPC, $SWEEP_SEEDS training seeds, then PPO fine-tuning"
mkdir -p "$OUT/distillation"
"$PYTHON" train/distill_study.py --seeds "$SWEEP_SEEDS" --held-out-seeds "$SEEDS" --scenarios pushes mismatch friction delay noise \
    --json "$OUT/distillation/results.json"
"$PYTHON" train/bundle.py collect "$OUT" --study reproduce --command "bash scripts/reproduce.sh" --started "$started" \
    --blocks "$OUT/blocks.tsv" --settings "timesteps=$TIMESTEPS" "held_out_seeds=$SEEDS" "robust_seeds=$ROBUST_SEEDS" \
    "sweep_seeds=$SWEEP_SEEDS" "pair_seeds=$PAIR_SEEDS" "gait_seeds=$GAIT_SEEDS"
echo "sweep summary: $OUT/sweep/summary.txt; plots and tables: $OUT/{full,thrust,robust,gait}/benchmark/; the bundle: $OUT/results.json"
