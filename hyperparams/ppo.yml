# PPO on BioEye-v0 (rl-baselines3-zoo syntax: `python -m rl_zoo3.train --algo ppo
# --gym-packages eye_gym --env BioEye-v0` reads this file too).
# Chosen on the project's 2-core machine (docs/rl.md has the probes and their numbers):
# - 8 envs x 256 steps = 2048 steps per update, 10 epochs of batch 256, lr 3e-4;
# - gSDE exploration (use_sde; noise matrix resampled once per rollout) with log_std_init
#   -3.5: every change of command is billed by the energy term |u_k - u_{k-1}|^2 each 3 ms,
#   so SB3's default independent noise (std 1) drowns the return in noise cost, while
#   state-dependent noise is smooth in time;
# - target_kl 0.02: with so small a noise a step of the mean is a large KL; without the early
#   stop approx_kl ran at 0.1-0.36 with 70 % of the samples clipped and the policy oscillated
#   (24-target J between 3 and 9 over 400k steps). Probes at 120k steps, seed 0: gSDE +
#   target_kl J = 2.7 and still falling; plain Gaussian noise (log_std_init -2.5) + target_kl
#   J = 16 (it starts learning only after ~140k steps);
# - observation + reward normalisation (per-step rewards span 1e-3..10);
# - no reward shaping (with it: J 7.2 at 140k steps against 1.9 without);
# - gamma 0.999, gae_lambda 0.98: the objective is the undiscounted episode cost (<= 75 steps)
#   and gamma 0.99 discounts the accuracy window at the end by ~0.5; seed 0, 500k steps, best
#   24-target J: 1.246 (gamma 0.999) against 1.330 (0.99) and 1.284 (gamma 1.0). Neither
#   1.5M steps (1.261), [256, 256] networks (1.415) nor lr 1e-4 (1.336) did better.
# Every run: eye_gym.agents.callbacks.BioEyeRunCallback evaluates on the fixed 24-target set with the
# exact cost (never the shaping), saves VecNormalize with checkpoints and the best model, and
# writes metadata.json; the Monitor CSV keeps the gaze error, saccade end and success.
# Batched training (one compiled step for all eyes): `train.py --vec-env batched`, or add
# `vec_env_wrapper: eye_gym.agents.vec_env.batched` here (then n_envs >= 256 pays, see docs/rl.md).
BioEye-v0:
  callback:
    - eye_gym.agents.callbacks.BioEyeRunCallback
  monitor_kwargs: "dict(info_keywords=('gaze_error_deg', 'saccade_end_ms', 'is_success'))"
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 5e5
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 256
  batch_size: 256
  gae_lambda: 0.98
  gamma: 0.999
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  target_kl: 0.02
  use_sde: True
  sde_sample_freq: -1
  policy_kwargs: "dict(log_std_init=-3.5, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# PPO on BioEyePlan-v0 (RL over whole open-loop plans; eye_gym/envs/plan.py, docs/rl_plan.md):
# one step per episode = one saccade, reward -J of the whole plan, so gamma and gae_lambda do
# not matter (the advantage is r - V(s)). Batched: each step plays 256 plans in one compiled
# loop (eye_gym.envs.plan_vector). Starts: the mixture of zero, resting eccentric (up to 30 deg)
# and continuous starts, goals 4-50 deg from the start (the held-out continuous sequence has
# saccades up to 50 deg). The evaluation callback scores the fixed 24-target set from primary
# with the exact cost.
BioEyePlan-v0:
  callback:
    - eye_gym.agents.callbacks.BioEyeRunCallback
  monitor_kwargs: "dict(info_keywords=('gaze_error_deg', 'saccade_end_ms', 'is_success'))"
  vec_env_wrapper: eye_gym.agents.vec_env.batched
  env_kwargs:
    start_mode: mix
    random_start_max_deg: 30.0
    goal_amplitude_deg: [4.0, 50.0]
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
