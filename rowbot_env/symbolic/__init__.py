"""The model as symbols: eq. 1 and the environment's RK4 step as CasADi expressions
(:mod:`rowbot_env.symbolic.casadi_model`), for a user's own MPC or linearisation.

CasADi is an optional dependency (``pip install "rowbot-env[mpc]"``); it is imported
only when a function of :mod:`rowbot_env.symbolic.casadi_model` is called, never by
``import rowbot_env``.
"""
