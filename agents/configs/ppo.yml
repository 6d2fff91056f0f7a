# PPO on the figure eight, RL Baselines3 Zoo format (rowbot-train --algo ppo, or
# python -m rl_zoo3.train --algo ppo --env RowBot/FigureEight-v0 --gym-packages rowbot_env
# --conf-file agents/configs/ppo.yml). A new randomised plant every episode (domain
# randomisation, rowbot_agents.plants.RandomPlant); the direct command is the action, scaled to
# [-1, 1] by Gymnasium's RescaleAction (without it PPO's Gaussian explores omega_ref with
# the same 0.22 standard deviation on a +-3 rad/s range as u_ref on +-1 m/s, and did not
# learn the task: README, Learned agents).
RowBot/FigureEight-v0:
  n_envs: 8
  n_timesteps: 3000000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.plants.RandomPlant: {}
    - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
# PPO on the figure eight's -v1 (the observation in the body frame, invariant to the
# world's orientation; issue 17): the same hyperparameters as -v0 above.
# rowbot-train --algo ppo --env RowBot/FigureEight-v1
RowBot/FigureEight-v1:
  n_envs: 8
  n_timesteps: 3000000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.plants.RandomPlant: {}
    - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
# PPO on the row crop: the direct command is the action. The task's own realities (tank,
# drift, slip, bumps, RTK-GNSS errors) randomise every episode; no plant wrapper.
# rowbot-train --algo ppo --env RowBot/RowCrop-v0
RowBot/RowCrop-v0:
  n_envs: 8
  n_timesteps: 2000000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
# PPO on the row crop's -v1 (the observation in the body frame, invariant to the field's
# orientation; issue 17), the direct command scaled to [-1, 1] by RescaleAction: the
# issue's probe with both finished the default field after 600 k steps, neither alone
# did. The task's realities randomise every episode; no plant wrapper.
# rowbot-train --algo ppo --env RowBot/RowCrop-v1
RowBot/RowCrop-v1:
  n_envs: 8
  n_timesteps: 600000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
