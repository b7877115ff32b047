# PPO on BioEye-v0 (rl-baselines3-zoo syntax: `python -m rl_zoo3.train --algo ppo
# --gym-packages eye_gym --env BioEye-v0` reads this file too).
# Chosen on this 2-core machine (docs/rl.md): 8 envs x 256 steps = 2048 steps per update,
# log_std_init -1 (std 0.37 in [-1, 1]) because action noise is billed by the energy term,
# observation + reward normalisation (per-step rewards are 1e-3..1).
BioEye-v0:
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 3e5
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 256
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
