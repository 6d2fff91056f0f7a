# PPO on the row crop's -v1 with a new field and plant every episode
# (rowbot_agents.field_sets.RandomField: the default field under drawn plants, turned, of
# other layouts, on a slope; start seeds below MAX_TRAINING_SEED, so no draw is a case of
# the validation or held-out field sets). Checkpoints are selected on the fixed field set
# "validation" (rowbot_agents.train.validation_specs); the held-out set is never seen.
# Otherwise ppo.yml's RowBot/RowCrop-v1 entry (the shipped ppo_rowcrop_v1, trained on the
# default field only) with a longer horizon (gamma 0.99: a headland turn lasts longer
# than 0.98's 50 steps), a wider network and more steps (issue 17's agent bar: <= 30 min
# of CPU). The shipped ppo_rowcrop_fields (its card) comes from it and, after it, from
# ppo_rowcrop_fields_fine.yml (started from this run's best model: --init-from).
# rowbot-train --algo ppo --env RowBot/RowCrop-v1 --conf-file agents/configs/ppo_rowcrop_fields.yml
#   --seed 0 --torch-threads 1 --eval-freq 50000 --save-freq 50000 --run-name fields
RowBot/RowCrop-v1:
  n_envs: 8
  n_timesteps: 2000000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.5)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - rowbot_agents.field_sets.RandomField: {}
    - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
