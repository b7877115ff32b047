# SAC on BioEye-v0 (rl-baselines3-zoo syntax).
# Throughput on this 2-core machine (docs/rl.md): 4 envs stepped together, one gradient step
# of batch 256 per vector step (4 transitions), [128, 128] networks.
BioEye-v0:
  n_envs: 4
  policy: 'MlpPolicy'
  n_timesteps: !!float 6e4
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.99
  tau: 0.01
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"
