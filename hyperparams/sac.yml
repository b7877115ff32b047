# SAC on BioEye-v0 (rl-baselines3-zoo syntax).
# Chosen on the project's 2-core machine (docs/rl.md has the probes and their numbers):
# - throughput: 8 envs stepped together and one gradient step (batch 256) per vector step,
#   i.e. 1 update per 8 transitions, [128, 128] networks: 110-330 env steps/s here (load
#   dependent) against ~60 with SB3's defaults (1 env, 1 update per transition, [256, 256]);
# - gSDE exploration (noise resampled every 8 steps), log_std_init -3: smooth, small action
#   noise, since every change of command is billed by the energy term;
# - lr 3e-4, tau 0.005 (SB3's defaults): probes at 40k steps, seed 0, 24-target J:
#   lr 7.3e-4 / tau 0.01 best 4.8 (20k) then 6-8; lr 3e-4 / tau 0.005 2.4 (35k), 2.8 (40k);
#   lr 7.3e-4 with plain Gaussian noise 3.5 (20k) then 5-10; ent_coef auto_0.01 34 (30k);
# - potential-based shaping (eye_gym.agents.rl.PotentialShaping, Phi = -lambda_A W |x_G - r|^2 = the
#   accuracy cost of stopping where the eye is, Phi = 0 at termination), which keeps the
#   optimal policy (Ng et al. 1999); the EvalCallback and every reported number use the exact
#   cost. Probe (seed 0, the earlier cost lambda_A 30 / lambda_E 0.1 / beta 0.004): without
#   it SAC reached J = 4.2 at 30k steps, with it J = 1.7.
# Every run: eye_gym.agents.rl.callbacks.BioEyeRunCallback evaluates on the fixed 24-target set with the
# exact cost (never the shaping), saves VecNormalize with checkpoints and the best model, and
# writes metadata.json; the Monitor CSV keeps the gaze error, saccade end and success.
# v1: batched VecEnv (one compiled step for all eyes) of 32 eyes with 4 gradient steps per
# vector step keeps sac.yml's replay ratio of 1 update per 8 transitions; the start mixture
# and goal range of ppo.yml (the evaluation's starts); budget 400k steps (v0 plateaued by 35k-60k).
BioEye-v0:
  callback:
    - eye_gym.agents.rl.callbacks.BioEyeRunCallback
  monitor_kwargs: "dict(info_keywords=('gaze_error_deg', 'saccade_end_ms', 'is_success'))"
  vec_env_wrapper: eye_gym.agents.rl.vec_env.batched
  n_envs: 32
  env_kwargs:
    start_mode: mixture
    random_start_max_deg: 30.0
    goal_amplitude_deg: [2.0, 50.0]
  policy: 'MlpPolicy'
  n_timesteps: !!float 4e5
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  env_wrapper:
    - eye_gym.agents.rl.PotentialShaping
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 4
  gamma: 0.99
  tau: 0.005
  ent_coef: 'auto'
  use_sde: True
  sde_sample_freq: 8
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-3.0)"
