# SAC on the row crop, trained on a field of short rows (see ppo_rowcrop_short_rows.yml).
# rowbot-train --algo sac --env RowBot/RowCrop-v0 --conf-file agents/configs/sac_rowcrop_short_rows.yml
RowBot/RowCrop-v0:
  n_envs: 4
  n_timesteps: 300000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128])"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_kwargs: "dict(field=dict(n_rows=8, length=3.0))"
  learning_rate: 0.0007
  buffer_size: 300000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
