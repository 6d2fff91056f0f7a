"""The adaptive dynamic controller, eq. 36 (the paper's sec. III-D)::

    nu_ref = D_hat sigma + E theta_hat,   theta_hat_dot = Gamma Phi eps

the dynamic controller of eq. 14 (:mod:`rowbot_baselines.dynamic`) fed at every period by the
estimator of eqs. 25-34 (:mod:`rowbot_baselines.estimator`). The two are independent parts
(modular design): the estimator only reads the observation, including the command
actually applied (``last_command``), so it does not care which controller produced it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import BaselineController, BatchMemory, ControllerContext, Fields
from .dynamic import DynamicController
from .estimator import ParameterEstimator


class AdaptiveDynamicController(BaselineController):
    """Eq. 36 as a policy.

    Arguments:
        context: the environment's declared configuration.
        **gains: those of :class:`~rowbot_baselines.dynamic.DynamicController` (``k_1, k_2``,
            ``k_x, k_y, l_x, l_y``) and of
            :class:`~rowbot_baselines.estimator.ParameterEstimator` (``gamma, lam, theta_min``);
            ``theta_hat`` is the initial estimate theta_hat(0) (default the paper's
            theta_hat_0 = [1, 1, 0, 1, 0, 1]).
    """

    name = "adaptive_dynamic"
    parts = (DynamicController, ParameterEstimator)

    def __init__(self, context: ControllerContext, **gains: Any) -> None:
        super().__init__(context)
        gains = self.with_part_defaults(gains)
        own = set(ParameterEstimator.gain_names()) - {"theta_hat"}
        estimator_gains = {k: gains.pop(k) for k in sorted(own) if k in gains}
        self.dynamic = DynamicController(context, **gains)
        self.estimator = ParameterEstimator(context, theta_hat=self.dynamic.theta_hat,
                                            **estimator_gains)

    @property
    def theta_hat(self) -> np.ndarray:
        """The current estimates, shape ``(n_envs, 6)``."""
        return self.estimator.theta_hat

    def memories(self) -> tuple[BatchMemory, ...]:
        return (self.estimator.memory,)

    def act(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        return self.dynamic.command(fields, self.estimator.update(fields, fresh))

    def act_one(self, row: list[float], fresh: bool) -> tuple[float, float]:
        v, c = self.at["velocity"], self.at["last_command"]
        theta = self.estimator.update_one(row[v], row[v + 1], row[c:c + 2], fresh)
        return self.dynamic.command_one(row, theta)
