# Fine-tuning of ppo_rowcrop_fields.yml's run on the centimetre scale (issue 17's agent bar:
# the best agent's held-out lateral RMS no worse than the best baseline's, <= 30 min of
# CPU in all, that run's included). Started from that run's best model (--init-from, with
# its VecNormalize statistics: --init-normalization); the same pipeline (RandomField,
# RescaleAction, the network), so the weights fit, with:
# * a training-only reward: reward_error_scale 0.01 m instead of the task's 0.05 m, so
#   the tracking term exp(-e/e_s) is steep at 1-2 cm (at e = 1 cm its slope is 2.2x that
#   of 0.05 m). Checkpoints are still chosen by the validation fields' tracking and
#   lateral errors, which no reward changes, and every evaluation runs the unmodified
#   task (a shipped agent's pipeline holds no env_kwargs);
# * a third of the learning rate and twice the batch, to refine, not relearn.
# Tried (docs/learned_agents.md, "Fine-tuning on the centimetre scale"): e_s 0.02 and
# 0.1 m. The shipped ppo_rowcrop_fields (its card) comes from this config.
# rowbot-train --algo ppo --env RowBot/RowCrop-v1 --conf-file agents/configs/ppo_rowcrop_fields_fine.yml
#   --seed 0 --torch-threads 1 --eval-freq 50000 --save-freq 50000 --run-name fine01
#   --init-from logs/ppo/RowCrop-v1_fields/best_model.zip
#   --init-normalization logs/ppo/RowCrop-v1_fields/best_vecnormalize.pkl
RowBot/RowCrop-v1:
  n_envs: 8
  n_timesteps: 1000000
  policy: MlpPolicy
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.5)"
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_kwargs:
    reward_error_scale: 0.01
  env_wrapper:
    - rowbot_agents.field_sets.RandomField: {}
    - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0001
  clip_range: 0.2
  ent_coef: 0.0
