# SAC on the row crop's -v1 with a new field and plant every episode (RandomField, as in
# ppo_rowcrop_fields.yml: start seeds below MAX_TRAINING_SEED, checkpoints selected on the
# fixed field set "validation", the held-out set never seen). The direct command is the
# action; SB3's SAC squashes and rescales it itself, so no RescaleAction. Otherwise
# sac.yml's row-crop recipe with gamma 0.99 and more steps (issue 17's agent bar:
# <= 30 min of CPU). The shipped sac_rowcrop_fields (its card) comes from it.
# rowbot-train --algo sac --env RowBot/RowCrop-v1 --conf-file agents/configs/sac_rowcrop_fields.yml
#   --seed 0 --torch-threads 1 --eval-freq 50000 --save-freq 50000 --run-name fields
RowBot/RowCrop-v1:
  n_envs: 4
  n_timesteps: 800000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128])"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.field_sets.RandomField: {}
  learning_rate: 0.0007
  buffer_size: 300000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
