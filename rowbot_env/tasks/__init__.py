"""The tasks, one package each, composed on the environment layer (:mod:`rowbot_env.envs`)
and the simulation core (:mod:`rowbot_env.simulation`): ``figure_eight`` (the paper's
eq. 57) and ``row_crop`` (crop rows, headland turns, spraying)."""
