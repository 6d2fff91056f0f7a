# PPO on the row crop, trained on a field of short rows: 8 rows of 3 m instead of 4 of
# 10 m, so that an episode meets a headland turn every 6 s instead of every 24 s (the
# direct agents trained on the default field fail in its first turn; README, Learned
# agents). Evaluated on the default field. The direct command is the action.
# rowbot-train --algo ppo --env RowBot/RowCrop-v0 --conf-file agents/configs/ppo_rowcrop_short_rows.yml
RowBot/RowCrop-v0:
  n_envs: 8
  n_timesteps: 2000000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_kwargs: "dict(field=dict(n_rows=8, length=3.0))"
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
