"""The dynamic controller of eqs. 12-14 and 19 (Martins et al. 2008, the paper's
sec. III-B): inverse dynamics of eq. 11 driven by the kinematic controller of eq. 8::

    nu_ref = D_hat sigma + E theta_hat                              (eq. 14)
    sigma  = d(nu_ref^c)/dt + K (nu_ref^c - nu)                     (eqs. 13, 19)
    D_hat  = diag(theta_hat_1, theta_hat_2)
    E      = [[0, 0, -omega^2, u, 0, 0], [0, 0, 0, 0, u omega, omega]]   (eq. 15)

With ``theta_hat = theta`` the velocity error obeys ``nu_tilde_dot = -K nu_tilde``
(eq. 22).

``d(nu_ref^c)/dt`` is computed analytically
(:meth:`rowbot_baselines.kinematic.KinematicController.reference`): differentiating
``nu_ref^c = A^{-1}(psi) (hd_dot + L tanh(L^{-1} K h_tilde))`` needs ``psi_dot = omega``,
``hd_ddot`` (obs ``reference_acceleration_world``) and ``h_tilde_dot = hd_dot - A(psi)
[u, omega]`` (eq. 6, measured u, omega), all in the observation. A numerical derivative
of the sampled nu_ref^c would amplify noise by 1/dt, and filtering it would add lag
to the very loop this controller is meant to speed up.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from .base import BaselineController, ControllerContext, Fields, Num, positive_gain
from .kinematic import KinematicController
from rowbot_env.simulation.model import THETA_PRESETS, resolve_theta

PAPER_THETA_HAT0: tuple[float, ...] = THETA_PRESETS["paper_initial_estimate"]
"""The paper's initial estimate theta_hat_0 = [1, 1, 0, 1, 0, 1] (sec. IV)."""


def eq14(theta_hat: Sequence[Num], sigma_u: Num, sigma_omega: Num, u: Num, omega: Num
         ) -> tuple[Num, Num]:
    """``D_hat sigma + E theta_hat`` of eq. 14 on components: each a Python float (one
    env) or a column of a batch; ``theta_hat`` its 6 entries."""
    th = theta_hat
    u_ref = th[0] * sigma_u - th[2] * omega * omega + th[3] * u
    omega_ref = th[1] * sigma_omega + th[4] * u * omega + th[5] * omega
    return u_ref, omega_ref


def inverse_dynamics(theta_hat: np.ndarray, sigma: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """``D_hat sigma + E theta_hat`` of eq. 14 for a batch: ``theta_hat`` ``(6,)`` or
    ``(n, 6)``, ``sigma`` and ``nu = [u, omega]`` ``(n, 2)``; returns ``(n, 2)``."""
    th = np.broadcast_to(theta_hat, (len(sigma), 6))
    return np.stack(eq14(list(th.T), sigma[:, 0], sigma[:, 1], nu[:, 0], nu[:, 1]), axis=-1)


class DynamicController(BaselineController):
    """Eq. 14 with a fixed estimate ``theta_hat``, as a policy.

    Arguments:
        context: the environment's declared configuration.
        k_1, k_2: gains [1/s] of the velocity loop, ``K = diag(k_1, k_2)`` (eq. 19), > 0.
        theta_hat: the estimate of eq. 14, 6 numbers or a preset name of
            ``rowbot_env.THETA_PRESETS``; default the paper's theta_hat_0 =
            [1, 1, 0, 1, 0, 1]. Pass the true theta for the known-model case (eq. 22).
        **kinematic_gains: ``k_x, k_y, l_x, l_y`` of the kinematic controller (eq. 8)
            that gives nu_ref^c.
    """

    name = "dynamic"
    parts = (KinematicController,)
    part_defaults: ClassVar[Mapping[str, Any]] = {  # eq. 8 gains, scripts/tune_baselines.py
        "k_x": 3.0,  # scripts/tune_baselines.py: slow, episode RMS 0.0311 m (lap 2 0.0055)
        "k_y": 3.0,  # scripts/tune_baselines.py: 0.0311 m (k_x = k_y on the grid)
        "l_x": 0.2,  # scripts/tune_baselines.py: 0.0311 m
        "l_y": 0.2,  # scripts/tune_baselines.py: 0.0311 m (l_x = l_y on the grid)
    }

    def __init__(
        self,
        context: ControllerContext,
        *,
        # scripts/tune_baselines.py, slow: episode RMS 0.0311 m, lap 2 0.0055 m, command
        # TV lap 2 15.9, the 3rd grid point; no failure from seeds 0-39 of the study's
        # start spread on slow or fast, with theta_hat_0 or the true theta. The two
        # better points have k_1 = k_2 = 16 (best: 0.0306 m, lap 2 0.0027 m): with
        # theta_hat_0 (theta_hat_2 = 1 against theta_2 = 0.4) the sampled yaw-rate loop
        # then limit-cycles, omega_ref flipping sign every period (TV lap 2 474 on slow,
        # 1223 on fast; omega_ref between its +-3 rad/s limits on fast). Every k_12 = 16
        # point of the grid does. The adaptive dynamic controller uses these gains too
        # (it is eq. 14 plus the estimator of eq. 34).
        k_1: float = 8.0,  # scripts/tune_baselines.py: slow, episode RMS 0.0311 m
        k_2: float = 8.0,  # scripts/tune_baselines.py: 0.0311 m (k_1 = k_2 on the grid)
        theta_hat: str | Sequence[float] | np.ndarray = PAPER_THETA_HAT0,
        **kinematic_gains: float,
    ) -> None:
        super().__init__(context)
        self.kinematic = KinematicController(context, **self.with_part_defaults(kinematic_gains))
        self.K = np.array([positive_gain("k_1", k_1), positive_gain("k_2", k_2)])
        self.theta_hat = np.array(resolve_theta(theta_hat, name="theta_hat"))
        self._gains: tuple[float, float] = (float(self.K[0]), float(self.K[1]))

    def command(self, fields: Fields, theta_hat: np.ndarray | None = None) -> np.ndarray:
        """Eq. 14 with ``theta_hat`` (``(6,)`` or ``(n_envs, 6)``, default the fixed one)."""
        nu_c, nu_c_dot = self.kinematic.reference(fields, derivative=True)
        nu = fields["velocity"]
        sigma = nu_c_dot + self.K * (nu_c - nu)
        return inverse_dynamics(self.theta_hat if theta_hat is None else theta_hat, sigma, nu)

    def command_one(self, row: list[float], theta_hat: Sequence[float] | None = None
                    ) -> tuple[float, float]:
        """:meth:`command` for one env's observation ``row`` (Python floats): the same
        numbers bit for bit."""
        u_c, omega_c, u_c_dot, omega_c_dot = self.kinematic.reference_one(row, derivative=True)
        v = self.at["velocity"]
        u, omega = row[v], row[v + 1]
        k_1, k_2 = self._gains
        return eq14(self.theta_hat.tolist() if theta_hat is None else theta_hat,
                    u_c_dot + k_1 * (u_c - u), omega_c_dot + k_2 * (omega_c - omega), u, omega)

    def act(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        return self.command(fields)

    def act_one(self, row: list[float], fresh: bool) -> tuple[float, float]:
        return self.command_one(row)
