# PPO on BioEye-v0 (rl-baselines3-zoo syntax: `python -m rl_zoo3.train --algo ppo
# --gym-packages eye_gym --env BioEye-v0` reads this file too).
# Trained where the env is fast: 256 eyes in one batched VecEnv (vec_env_wrapper below; one
# compiled step for all eyes), 64 steps each = 16,384 steps per update, 10 epochs of batch 1024.
# Chosen on the project's 2-core machine (docs/rl.md has every probe and its number):
# - starts: `start_mode: mixture` (zero 0.25, random 0.25, continuous 0.5) with random starts up
#   to 30 deg and goal amplitudes 2-50 deg: the evaluation's starts and amplitudes (the held-out
#   continuous sequence has a 49.6 deg saccade); v0 agents trained from primary only failed in
#   continuous sequences (J 6-24);
# - gSDE exploration (use_sde; noise matrix resampled once per rollout) with log_std_init
#   -3.5: every change of command is billed by the energy term |u_k - u_{k-1}|^2 each 3 ms,
#   so SB3's default independent noise (std 1) drowns the return in noise cost, while
#   state-dependent noise is smooth in time;
# - target_kl 0.02: with so small a noise a step of the mean is a large KL; without the early
#   stop PPO oscillated (8-env probes: approx_kl 0.1-0.36, 70 % of the samples clipped);
# - observation + reward normalisation (per-step rewards span 1e-3..10); every observation
#   entry varies over the mixture (tests/test_env.py checks it);
# - no reward shaping (8-env probe: J 7.2 at 140k steps with it, 1.9 without);
# - gamma 1.0, gae_lambda 0.98: the objective is the undiscounted episode cost (<= 75 steps);
#   gamma 0.99 discounts the accuracy window at the end by ~0.5; with a [256, 256] value
#   network (policy [64, 64]): the value of an undiscounted return of <= 75 steps over the
#   whole start x goal mixture; at 20M steps seeds 0 / 1 reached 24-target J 1.014 / 0.982
#   where gamma 0.999 with a [64, 64] value network reached 1.069 / 1.100;
# - batch 1024 and lr 1e-4: with batch 4096 / lr 3e-4 target_kl stopped every update after 1-2
#   epochs (~5 gradient steps per 16k samples) and the 24-target J stalled at 1.4-1.5 from 5M
#   to 19M steps; batch 1024 / lr 1e-4 reached 1.14 at 4M and was still falling.
# The shipped PPO then fine-tunes this entry's model through a low-pass action map (the
# second phase, docs/rl.md "v2"): `-i <run> -n 4000000 -params "env_wrapper:{'eye_gym.agents.
# rl.LowPassAction': {'alpha': 0.25}}"`. The energy term bills |u_k - u_{k-1}|^2, and the
# absolute-action policy jumped (v1's 3 largest command steps were 70% of its J_E). Through the
# filter lambda_E J_E fell from 0.175 to 0.03 and the 24-target J from 0.976 to 0.889 in 2M
# steps (alpha 0.7 / 0.5 / 0.35 / 0.25 / 0.18 from the same model: 0.93 / 0.91 / 0.890 / 0.888 /
# 0.95 at 2M). From scratch through the filter it learns faster early (0.96 at 4M) but stays at
# 0.92-0.93 (16M), so the two phases.
# Every run: eye_gym.agents.rl.callbacks.BioEyeRunCallback evaluates on the fixed 24-target set with the
# exact cost (never the shaping), saves VecNormalize with checkpoints and the best model, and
# writes metadata.json; the Monitor CSV keeps the gaze error, saccade end and success.
BioEye-v0:
  callback:
    - eye_gym.agents.rl.callbacks.BioEyeRunCallback
  monitor_kwargs: "dict(info_keywords=('gaze_error_deg', 'saccade_end_ms', 'is_success'))"
  vec_env_wrapper: eye_gym.agents.rl.vec_env.batched
  n_envs: 256
  env_kwargs:
    start_mode: mixture
    random_start_max_deg: 30.0
    goal_amplitude_deg: [2.0, 50.0]
  policy: 'MlpPolicy'
  n_timesteps: !!float 5e7
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 64
  batch_size: 1024
  gae_lambda: 0.98
  gamma: 1.0
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 1e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  target_kl: 0.02
  use_sde: True
  sde_sample_freq: -1
  policy_kwargs: "dict(log_std_init=-3.5, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[256, 256]))"

# PPO on BioEyePlan-v0 (RL over whole open-loop plans; eye_gym/envs/plan.py, docs/rl_plan.md):
# one step per episode = one saccade, reward -J of the whole plan, so gamma and gae_lambda do
# not matter (the advantage is r - V(s)). Batched: each step plays 256 plans in one compiled
# loop (eye_gym.envs.plan_vector). Starts: the mixture of zero, resting eccentric (up to 30 deg)
# and continuous starts in equal parts (BioEye's start_mixture; not its default 0.25 / 0.25 /
# 0.5, which ppo-plan was not trained on), goals 4-50 deg from the start (the held-out continuous sequence has
# saccades up to 50 deg). The evaluation callback scores the fixed 24-target set from primary
# with the exact cost. plan_duration_prior main-sequence: action 0 = 0 plans the human
# main-sequence duration 2.2 A + 21 ms of the observed amplitude (x 2^a); with the default linear
# range (15-180 ms) every planned duration stayed at 85-94 ms whatever the amplitude (3M plans:
# 24-target J 0.874), with the prior 0.84 at 1.4M plans (docs/rl_plan.md).
BioEyePlan-v0:
  callback:
    - eye_gym.agents.rl.callbacks.BioEyeRunCallback
  monitor_kwargs: "dict(info_keywords=('gaze_error_deg', 'saccade_end_ms', 'is_success'))"
  vec_env_wrapper: eye_gym.agents.rl.vec_env.batched
  env_kwargs:
    start_mode: mixture
    start_mixture: {zero: 1.0, random: 1.0, continuous: 1.0}
    random_start_max_deg: 30.0
    goal_amplitude_deg: [4.0, 50.0]
    plan_duration_prior: main-sequence
  n_envs: 256
  policy: 'MlpPolicy'
  n_timesteps: !!float 3e6
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 8
  batch_size: 512
  gamma: 0.99
  gae_lambda: 1.0
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: lin_3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-2.0, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
