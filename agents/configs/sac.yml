# SAC on the figure eight, RL Baselines3 Zoo format (see ppo.yml). Randomised plants.
RowBot/FigureEight-v0:
  n_envs: 4
  n_timesteps: 150000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128])"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.plants.RandomPlant: {}
  learning_rate: 0.0007
  buffer_size: 300000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
# SAC on the figure eight's -v1 (the observation in the body frame, invariant to the
# world's orientation; issue 17): the same hyperparameters as -v0 above.
# rowbot-train --algo sac --env RowBot/FigureEight-v1 -n 300000
RowBot/FigureEight-v1:
  n_envs: 4
  n_timesteps: 150000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128])"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.plants.RandomPlant: {}
  learning_rate: 0.0007
  buffer_size: 300000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
# SAC on the row crop (see ppo.yml's row-crop entry): the direct command is the action.
RowBot/RowCrop-v0:
  n_envs: 4
  n_timesteps: 300000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128])"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: 0.0007
  buffer_size: 300000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
