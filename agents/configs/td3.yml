# TD3 on the figure eight, RL Baselines3 Zoo format (see ppo.yml). Randomised plants.
RowBot/FigureEight-v0:
  n_envs: 4
  n_timesteps: 150000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128])"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.plants.RandomPlant: {}
  noise_type: normal
  noise_std: 0.1
  learning_rate: 0.0007
  buffer_size: 300000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
