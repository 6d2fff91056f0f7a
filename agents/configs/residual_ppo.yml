# Residual PPO: the action, in [-1, 1]^2, times scale (0.1 m/s, 0.3 rad/s) is added to the
# adaptive dynamic controller's command (rowbot_agents.wrappers.ResidualWrapper). Randomised
# plants. rowbot-train --algo ppo --conf-file agents/configs/residual_ppo.yml
RowBot/FigureEight-v0:
  n_envs: 8
  n_timesteps: 400000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.plants.RandomPlant: {}
    - rowbot_agents.wrappers.ResidualWrapper: {baseline: adaptive_dynamic, scale: [0.1, 0.3]}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0001
  clip_range: 0.1
  ent_coef: 0.0
# Residual PPO on the figure eight's -v1 (the observation in the body frame; issue 17):
# the same hyperparameters as -v0 above; the adaptive dynamic controller reads -v1's
# observation too. rowbot-train --algo ppo --env RowBot/FigureEight-v1 --conf-file agents/configs/residual_ppo.yml
RowBot/FigureEight-v1:
  n_envs: 8
  n_timesteps: 400000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.plants.RandomPlant: {}
    - rowbot_agents.wrappers.ResidualWrapper: {baseline: adaptive_dynamic, scale: [0.1, 0.3]}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0001
  clip_range: 0.1
  ent_coef: 0.0
