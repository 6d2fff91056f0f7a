# Residual SAC: the action, in [-1, 1]^2, times scale (0.1 m/s, 0.3 rad/s) is added to the
# adaptive dynamic controller's command (rowbot_agents.wrappers.ResidualWrapper). Randomised
# plants. rowbot-train --algo sac --conf-file agents/configs/residual_sac.yml
RowBot/FigureEight-v0:
  n_envs: 4
  n_timesteps: 100000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128])"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.plants.RandomPlant: {}
    - rowbot_agents.wrappers.ResidualWrapper: {baseline: adaptive_dynamic, scale: [0.1, 0.3]}
  learning_rate: 0.0007
  buffer_size: 300000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
