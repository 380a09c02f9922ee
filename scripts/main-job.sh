#!/usr/bin/env bash
# The main job on a fresh machine: install the package, then three blocks.
#  1. The sweep (train/sweep.py on a local Ray, one CPU per trial): PPO in the paper's channels
#     (thrust and hip torques; train/train.py's defaults: residual actions around the built-in
#     reference) and in the thrust-only channel, 5 training seeds each, every trial benchmarked on
#     the held-out seeds, against the NMPCs of the same channels (the paper's window-only one and
#     the one that plans across the impact); the summary (median, IQM with 95 % stratified-bootstrap
#     intervals over seeds, probability of improvement over each NMPC) in runs/main/sweep/.
#  2. Seed 0 of each channel set (copied to runs/main/{full,thrust}/) benchmarked against every
#     baseline: the NMPCs, the default thrust law and zero thrust.
#  3. Robustness: train a PPO policy under model mismatch and pushes (--scenario robust), and
#     $PAIR_SEEDS training seeds of one with two thrusters thrusting through the whole gait
#     (thrusters="pair", thrust_phases="gait", --scenario robust-gait-strong-pushes: mismatch and
#     pushes up to 0.06 N s; of the 16 envs six on a ground of friction 0.26 the controllers know,
#     two with pushes up to 0.12 N s, two each with a single-support torque limit of 0.8 and
#     0.7 N m, between and below the Fig. 9 presets), its residual actions in single support
#     around the NMPC baseline's stance guard (--residual-single-support guard, corrections of up
#     to 5 N) inside the guard's margins (--residual-shield), its friction penalty also on the
#     cone 0.8 mu of the nominal model (--env friction_reward_backoff=0.2, docs/MODEL.md §15).
#     Every scenario of train/scenarios.py on the validation seeds (20000 on) for those seeds and
#     the pair robot's NMPCs with their stance guard (docs/MODEL.md §18); train/select_policy.py
#     picks one seed by its rule (fewest points below the better NMPC) into
#     runs/main/robust-gait/selected/. Then every scenario on the benchmark's seeds for the learned
#     policies and every baseline, the paper's robot's and the pair robot's (its NMPCs and its
#     reference alone: the default law with the stance guard), and the pair seeds' point-by-point
#     comparison with the better NMPC there.
#  4. Thrust through the whole gait with two thrusters (issue 15): PPO with thrusters="pair",
#     thrust_phases="gait" under pushes (--scenario hard-pushes), $GAIT_SEEDS training seeds, each
#     benchmarked on the nominal, pushes and strong-pushes scenarios beside the window-only
#     policies (the paper's channels' learned policy and NMPC, the thrust-only NMPC, the default law)
#     and the pair robot's full NMPC with its stance guard.
# Prints the tables and writes runs/main/sweep/ (summary.txt/csv/json/png, trials.csv, the trials'
# folders under trials/), runs/main/robust-gait/ (the pair seeds, validation/, selected/) and
# runs/main/{full,thrust,robust,gait}/benchmark/ (benchmark.png,
# results.json/csv; the robustness and gait blocks also curve_*.png). Rerun in the same checkout with the
# same settings, the sweep resumes (finished trials are kept).
#   TIMESTEPS=600000 SEEDS=50 SWEEP_SEEDS=5 ROBUST_SEEDS=40 PAIR_SEEDS=5 GAIT_SEEDS=5 bash scripts/main-job.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
TIMESTEPS="${TIMESTEPS:-600000}"
SEEDS="${SEEDS:-50}"
ROBUST_SEEDS="${ROBUST_SEEDS:-40}"
SWEEP_SEEDS="${SWEEP_SEEDS:-5}"
GAIT_SEEDS="${GAIT_SEEDS:-5}"
PAIR_SEEDS="${PAIR_SEEDS:-5}"
export PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_ROOT_USER_ACTION=ignore
"$PYTHON" -m pip install --quiet "maturin>=1.9.4,<2" "numpy>=1.24" "gymnasium>=1.0" "stable-baselines3>=2.3" matplotlib tensorboard tqdm rich \
    "ray[tune]>=2.41" "rliable>=1.2" "pandas<3"
wheel_dir="$(mktemp -d)"
trap 'rm -rf "$wheel_dir"' EXIT
"$PYTHON" -m maturin build --release --interpreter "$PYTHON" --out "$wheel_dir"
"$PYTHON" -m pip install --quiet --force-reinstall --no-deps "$wheel_dir"/thruster_biped-*.whl

echo "== the sweep: PPO, the paper's channels and thrust only, $SWEEP_SEEDS training seeds each =="
"$PYTHON" train/sweep.py --algos ppo --channels full thrust --seeds "$SWEEP_SEEDS" --timesteps "$TIMESTEPS" \
    --eval-seeds "$SEEDS" --eval-gait-steps 20 --baselines nmpc-full nmpc-full-impact nmpc nmpc-impact --out runs/main/sweep
for channels in full thrust; do  # seed 0 of each channel set: the policy of blocks 2 and 3 and of train/figures.py
    run="runs/main/sweep/trials/ppo-$channels-residual-nominal_seed0/run"
    mkdir -p "runs/main/$channels"
    cp "$run/final_model.zip" "$run/final_model_vecnormalize.pkl" "$run/run.json" "runs/main/$channels/"
done

echo "== seed 0 against every baseline: the paper's channels (thrust and hip torques) =="
"$PYTHON" train/benchmark.py --policies runs/main/full/final_model.zip nmpc-full nmpc-full-impact default zero \
    --seeds "$SEEDS" --gait-steps 20 --out runs/main/full/benchmark

echo "== seed 0 against every baseline: thrust only =="
"$PYTHON" train/benchmark.py --policies runs/main/thrust/final_model.zip nmpc nmpc-impact default \
    --seeds "$SEEDS" --gait-steps 20 --out runs/main/thrust/benchmark

echo "== robustness: every scenario =="
pair_gait="thrusters=pair,thrust_phases=gait"
"$PYTHON" train/train.py --algo ppo --scenario robust --timesteps "$TIMESTEPS" --out runs/main/robust
# The pair robot's robust policy: residual around the NMPC baseline's stance guard, shielded;
# $PAIR_SEEDS training seeds, two at a time (one core each, as the sweep's trials).
train_pair_seed() {
    RAYON_NUM_THREADS=1 "$PYTHON" train/train.py --algo ppo --action-mode full --thrusters pair --thrust-phases gait \
        --scenario robust-gait-strong-pushes --residual-single-support guard --residual-shield --residual-thrust-scale 5 \
        --env friction_reward_backoff=0.2 --seed "$1" --timesteps "$TIMESTEPS" --out "runs/main/robust-gait/seed$1" --no-progress-bar \
        > "runs/main/robust-gait/seed$1.log" 2>&1
}
mkdir -p runs/main/robust-gait
robust_gait_policies=()
pids=()
for seed in $(seq 0 $((PAIR_SEEDS - 1))); do
    train_pair_seed "$seed" &
    pids+=("$!")
    robust_gait_policies+=("runs/main/robust-gait/seed$seed/final_model.zip")
    if (( ${#pids[@]} == 2 )) || (( seed == PAIR_SEEDS - 1 )); then
        for pid in "${pids[@]}"; do wait "$pid"; done
        pids=()
    fi
done
tail -n 3 runs/main/robust-gait/seed*.log
pair_references=("nmpc:$pair_gait" "nmpc-full:$pair_gait")
echo "-- the pair robot's policy, selected on the validation seeds (20000 on) by train/select_policy.py's rule --"
"$PYTHON" train/benchmark.py --scenario all --seeds "$ROBUST_SEEDS" --seed-base 20000 --gait-steps 20 \
    --out runs/main/robust-gait/validation --policies "${pair_references[@]}" "${robust_gait_policies[@]}" \
    > runs/main/robust-gait/validation.log
"$PYTHON" train/select_policy.py runs/main/robust-gait/validation/results.json --candidates "${robust_gait_policies[@]}" \
    --references "${pair_references[@]}" --copy-to runs/main/robust-gait/selected
"$PYTHON" train/benchmark.py --scenario all --seeds "$ROBUST_SEEDS" --gait-steps 20 --out runs/main/robust/benchmark \
    --policies zero default nmpc nmpc-full nmpc-full-impact runs/main/full/final_model.zip runs/main/robust/final_model.zip \
    "${pair_references[@]}" "default:$pair_gait,single_support=guard" "${robust_gait_policies[@]}"
echo "-- every pair-robot seed against the better NMPC, point by point, on the benchmark's seeds (a report, not a choice) --"
"$PYTHON" train/select_policy.py runs/main/robust/benchmark/results.json --candidates "${robust_gait_policies[@]}" \
    --references "${pair_references[@]}"

echo "== thrust through the whole gait, two thrusters: $GAIT_SEEDS training seeds under pushes =="
gait_policies=()
for seed in $(seq 0 $((GAIT_SEEDS - 1))); do
    "$PYTHON" train/train.py --algo ppo --action-mode thrust --thrusters pair --thrust-phases gait --scenario hard-pushes \
        --seed "$seed" --timesteps "$TIMESTEPS" --out "runs/main/gait/seed$seed" --no-progress-bar
    gait_policies+=("runs/main/gait/seed$seed/final_model.zip")
done
"$PYTHON" train/benchmark.py --scenario nominal pushes strong-pushes --seeds "$SEEDS" --gait-steps 20 --out runs/main/gait/benchmark \
    --policies "${gait_policies[@]}" "nmpc-full:$pair_gait" runs/main/full/final_model.zip nmpc-full nmpc default
echo "sweep summary: runs/main/sweep/summary.txt; plots and tables: runs/main/{full,thrust,robust,gait}/benchmark/"
