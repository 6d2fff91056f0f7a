# Residual PPO: the action, in [-1, 1]^2, times scale (0.3 m/s, 1.0 rad/s) is added to
# the kinematic controller's command (eq. 8) (rowbot_agents.wrappers.ResidualWrapper). Randomised
# plants. rowbot-train --algo ppo --conf-file agents/configs/residual_ppo_kinematic.yml
RowBot/FigureEight-v0:
  n_envs: 8
  n_timesteps: 400000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.plants.RandomPlant: {}
    - rowbot_agents.wrappers.ResidualWrapper: {baseline: kinematic, scale: [0.3, 1.0]}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
# Residual PPO on the figure eight's -v1 (the observation in the body frame; issue 17):
# the same hyperparameters as -v0 above. On -v1 the kinematic controller's saturation
# (eq. 8) acts on the forward and lateral errors (the env's Version History).
# rowbot-train --algo ppo --env RowBot/FigureEight-v1 --conf-file agents/configs/residual_ppo_kinematic.yml
RowBot/FigureEight-v1:
  n_envs: 8
  n_timesteps: 400000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.plants.RandomPlant: {}
    - rowbot_agents.wrappers.ResidualWrapper: {baseline: kinematic, scale: [0.3, 1.0]}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
