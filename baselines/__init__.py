"""The paper's controllers as baseline policies (numpy only).

=================== ======================================= ==========================
name                controller                              paper
=================== ======================================= ==========================
``kinematic``       trajectory tracking controller          eq. 8, sec. III-A
``dynamic``         dynamic controller, fixed theta_hat     eqs. 12-14, 19, sec. III-B
``adaptive_dynamic``dynamic controller + on-line estimator  eq. 36 (25-34), sec. III-D
``mrac``            direct MRAC with leakage                Table I, eq. 56, sec. III-E
``pure_pursuit``    pure pursuit on the preview points      (a practitioner's baseline)
``stanley``         Stanley's steering law                  (Hoffmann et al. 2007)
``lqr``             LQR about the reference, point h        (Siciliano et al. 2009)
``nmpc``            nonlinear MPC, the known model          eq. 1 (needs CasADi)
``adaptive_nmpc``   nonlinear MPC on theta_hat              eqs. 1, 25-34 (CasADi)
=================== ======================================= ==========================

Each follows Stable-Baselines3's ``predict`` protocol, so
``evaluate_policy(rowbot_baselines.make("mrac", env), env)`` runs it unchanged::

    import gymnasium as gym, rowbot_env, rowbot_baselines
    env = gym.make("RowBot/FigureEight-v0", dynamics="slow")
    controller = rowbot_baselines.make("adaptive_dynamic", env, gamma=2.0)
    obs, _ = env.reset(seed=0)
    action, _ = controller.predict(obs, episode_start=True)

The estimator of eqs. 25-34 also runs on its own beside any policy:
:class:`ParameterEstimator` (``estimator.observe(obs, episode_start)``).

This package imports only numpy, gymnasium and rowbot_env (the NMPC also CasADi,
when one is built).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

from .adaptive_dynamic import AdaptiveDynamicController
from .base import BaselineController, ControllerContext, controller_context
from .dynamic import PAPER_THETA_HAT0, DynamicController
from .estimator import ParameterEstimator
from .kinematic import KinematicController
from .mrac import MRACController
from .lqr_tracker import LQRTrackerController
from .nmpc import AdaptiveNMPCController, NMPCController
from .pure_pursuit import PurePursuitController
from .stanley import StanleyController

CONTROLLERS: dict[str, type[BaselineController]] = {
    cls.name: cls
    for cls in (KinematicController, DynamicController, AdaptiveDynamicController,
                MRACController, PurePursuitController,
                StanleyController, LQRTrackerController, NMPCController,
                AdaptiveNMPCController)
}
"""The baselines by name."""

if TYPE_CHECKING:
    from .base import EnvLike


def make(name: str, env: EnvLike, **gains: Any) -> BaselineController:
    """Build the baseline ``name`` for ``env`` (a gym ``Env``, possibly wrapped, a
    Gymnasium ``VectorEnv``, a Stable-Baselines3 ``VecEnv`` or a
    :class:`ControllerContext`) with ``gains`` overriding its defaults.

    Raises ``ValueError`` for an unknown name and ``TypeError`` for an unknown gain (both
    list the valid ones), ``ValueError`` for a bad gain value.
    """
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise ValueError(f"unknown baseline {name!r}; valid names: {list(CONTROLLERS)}")
    cls = CONTROLLERS[name]
    cls.check_gains(gains)
    context = controller_context(env)
    from_env = getattr(cls, "from_env", None)  # a baseline that reads the task (the NMPC)
    if from_env is not None and not isinstance(env, ControllerContext):
        return cast(BaselineController, from_env(env, context, **gains))
    return cls(context, **gains)


__all__ = [
    "CONTROLLERS", "PAPER_THETA_HAT0", "AdaptiveDynamicController", "AdaptiveNMPCController", "BaselineController",
    "ControllerContext", "DynamicController", "KinematicController", "MRACController",
    "LQRTrackerController", "NMPCController", "ParameterEstimator", "PurePursuitController",
    "StanleyController", "controller_context", "make",
]
