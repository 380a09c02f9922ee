# RL Zoo (rl_zoo3 >= 2.8, which reads env_kwargs from this file) hyperparameters of
# ThrusterBiped-v0: train/train.py's defaults, the main job's full-channel policy.
#
#   python -m rl_zoo3.train --algo ppo --env ThrusterBiped-v0 --gym-packages thruster_biped \
#       --conf-file train/hyperparams/ppo.yml --num-threads 1 --seed 0 \
#       --eval-env-kwargs action_mode:"'full'" residual:"dict()" max_gait_steps:20 reset_noise_scale:0.05
#
# PPO with SB3's defaults (n_epochs 10, gae_lambda 0.95, clip_range 0.2, net [64, 64]) except 64
# envs of 64-step rollouts, 512-sample minibatches (the fast recipe: docs/benchmarks.md, "Time to
# a policy that walks") and log_std_init -1 (the untrained corrections spread over a third of
# their range); VecNormalize of observations and rewards; the paper's channels (thrust and hip
# torques) as residual actions around the built-in reference. With --seed 0 RL Zoo trains the
# same weights as `python train/train.py --timesteps 600000`.
#
# --num-threads 1: torch's default threads contend with the envs for the cores (ten times slower
# on a 2-core machine). --eval-env-kwargs: RL Zoo builds its evaluation env without this file's
# env_kwargs (so the first evaluation fails on the observation size); --eval-freq -1 also works.
# rl_zoo3.enjoy reads them from the run. train/benchmark.py evaluates the saved model
# (logs/ppo/ThrusterBiped-v0_<n>/ThrusterBiped-v0.zip) with the env keywords of the run's
# ThrusterBiped-v0/config.yml and its vecnormalize.pkl.
ThrusterBiped-v0:
  n_envs: 64
  n_timesteps: !!float 6e5
  policy: 'MlpPolicy'
  n_steps: 64
  batch_size: 512
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  normalize: true
  policy_kwargs: "dict(log_std_init=-1)"
  env_kwargs:
    action_mode: full
    residual: {}
    max_gait_steps: 20
    reset_noise_scale: 0.05
