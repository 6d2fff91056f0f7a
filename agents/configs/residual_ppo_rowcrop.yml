# Residual PPO on the row-crop task: the action, in [-1, 1]^2, times scale (0.05 m/s,
# 0.15 rad/s) is added to the adaptive dynamic controller's command
# (rowbot_agents.wrappers.ResidualWrapper). The task's own realities (tank, drift, slip, bumps,
# RTK-GNSS errors) randomise every episode; no plant wrapper.
# rowbot-train --algo ppo --env RowBot/RowCrop-v0 --conf-file agents/configs/residual_ppo_rowcrop.yml
RowBot/RowCrop-v0:
  n_envs: 4
  n_timesteps: 60000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.wrappers.ResidualWrapper: {baseline: adaptive_dynamic, scale: [0.05, 0.15]}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0001
  clip_range: 0.1
  ent_coef: 0.0
# Residual PPO on the row crop's -v1 (the observation in the body frame, invariant to the
# field's orientation; issue 17): the same hyperparameters as -v0 above.
# rowbot-train --algo ppo --env RowBot/RowCrop-v1 --conf-file agents/configs/residual_ppo_rowcrop.yml
RowBot/RowCrop-v1:
  n_envs: 4
  n_timesteps: 60000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.wrappers.ResidualWrapper: {baseline: adaptive_dynamic, scale: [0.05, 0.15]}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0001
  clip_range: 0.1
  ent_coef: 0.0
