"""On-line estimation of theta by the normalised gradient method, eqs. 25-34 (the paper's
sec. III-C), discretised exactly for the control period.

Parametric model (eqs. 25-27): the inverse dynamics ``nu_ref = phi^T theta`` with
``phi^T = [[u_dot, 0, -omega^2, u, 0, 0], [0, omega_dot, 0, 0, u omega, omega]]``,
filtered by ``1 / Lambda(s)``, ``Lambda(s) = s + lambda``::

    z = nu_ref / Lambda(s),   Phi^T = phi^T / Lambda(s),   z = Phi^T theta

Since ``s u / (s + lambda) = u - lambda u / (s + lambda)``, the derivatives ``u_dot`` and
``omega_dot`` are never formed: only ``F(x) = x / (s + lambda)`` of the six signals
``u_ref, omega_ref, u, omega, -omega^2, u omega`` is needed.

Estimation error and law (eqs. 28, 29, 31, 34)::

    eps = (M^T M)^{-1} (z - Phi^T theta_hat),   theta_hat_dot = Gamma Phi eps

Normalisation, our reading of eq. 31: the paper wants ``M^T M = I + N_s^T N_s`` to be
a *diagonal* matrix and proposes ``M^T M = I + Phi^T Phi`` (2 x 2). We normalise each
output row i by its own ``m_i^2 = 1 + |Phi_i|^2`` (``Phi_i`` the i-th row of ``Phi^T``),
i.e. ``M^T M = I + diag(Phi^T Phi)``: the scalar normalisation of Ioannou & Sun [9]
(p. 172) applied per equation, which gives ``Phi M^{-1} in L_inf`` (eq. 30). For this
model it *is* eq. 31: the rows of ``Phi^T`` have disjoint supports (row 1 holds theta_1,
theta_3, theta_4, row 2 theta_2, theta_5, theta_6), so the off-diagonal entries
``Phi_1 . Phi_2`` of ``Phi^T Phi`` vanish.

Discretisation (control period dt, zero-order hold): ``x_{k+1} = e^{-lambda dt} x_k +
(1 - e^{-lambda dt}) / lambda * x_held`` is the exact solution of ``x_dot = -lambda x +
input`` for an input held over the period. The command is held by the plant, so the
filter of ``nu_ref`` (obs ``last_command``, the saturated command actually applied over
the previous period) is exact. The measured signals vary inside the period; we hold their
mean over the period's two ends (trapezoidal value), which removes the half-period lag
that holding the start value would put between ``z`` and ``Phi`` (a bias in theta_hat of
order dt). The gradient law is integrated by forward Euler: with the normalisation,
``dt Gamma |Phi_i|^2 / m_i^2 < dt max(Gamma)``, stable for ``dt max(Gamma) < 2``.

Projection (Ioannou & Sun [9], gradient method with projection): theta_hat_1 and
theta_hat_2 are inertias (they divide the accelerations in eq. 1 and scale sigma in
eq. 14) and are kept ``>= theta_min``. With a diagonal Gamma, clipping after each update
is the projection of the update onto the convex set ``{theta_1 >= theta_min_1, theta_2
>= theta_min_2}``, so the properties of eq. 34 (theta_hat, eps bounded) are kept.

Filters start at zero at an episode start: exact for a robot starting at rest (the
environments do); otherwise the mismatch decays as ``e^{-lambda t}``.

The estimator is its own component (sec. III-D, modular design): it runs beside any
controller by calling :meth:`ParameterEstimator.observe` with each observation.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .base import (
    BatchMemory,
    Component,
    ControllerContext,
    Fields,
    as_batch,
    controller_context,
    episode_starts,
    positive_gain,
    positive_gains,
)
from .dynamic import PAPER_THETA_HAT0
from rowbot_env.identification.regressor_form import (
    filtered_regressor,
    hold_gains,
    nonlinear_signals,
)
from rowbot_env.simulation.model import resolve_theta

if TYPE_CHECKING:
    from .base import EnvLike


class ParameterEstimator(Component):
    """The gradient estimator of eq. 34, one estimate per env.

    Arguments:
        context: the environment's declared configuration (or an env, see
            :func:`rowbot_baselines.base.controller_context`).
        theta_hat: initial estimate theta_hat(0) (6 numbers or a preset name); default
            the paper's theta_hat_0 = [1, 1, 0, 1, 0, 1].
        gamma: the diagonal of Gamma (eq. 34), one number for all or 6, > 0.
        lam: lambda [1/s] of the filter ``Lambda(s) = s + lambda`` (eq. 27), > 0.
        theta_min: lower bounds of the projection on theta_hat_1, theta_hat_2 [s], > 0.
    """

    def __init__(
        self,
        context: EnvLike,
        *,
        theta_hat: str | Sequence[float] | np.ndarray = PAPER_THETA_HAT0,
        # scripts/tune_baselines.py (adaptive dynamic controller, slow), with the dynamic
        # controller's default gains (k = 3, l = 0.2, k_12 = 8): episode RMS 0.0305 m,
        # lap 2 0.0012 m, the best gamma there; no failure from seeds 0-39 of the study's
        # start spread on slow or fast. The grid's best point (k = 2, l = 0.5, k_12 = 8,
        # gamma = 5: 0.0304 m, lap 2 0.0018 m) would need dynamic gains of its own and
        # make the comparison with the dynamic controller one of gains, not of
        # adaptation. The paper's real run uses Gamma = I (Fig. 6).
        gamma: float | Sequence[float] = 5.0,
        lam: float = 1.0,  # the paper's example Lambda(s) = s + 1 (eq. 27)
        theta_min: float | Sequence[float] = 0.01,  # [s]; the smallest preset is 0.0188 s
    ) -> None:
        self.context: ControllerContext = controller_context(context)
        self.theta_hat0 = np.array(resolve_theta(theta_hat, name="theta_hat"))
        self.gamma = positive_gains("gamma", gamma, 6)
        if not self.context.dt * float(np.max(self.gamma)) < 2.0:
            raise ValueError(
                f"gamma must satisfy dt * max(gamma) < 2 for the discretised gradient law "
                f"(eq. 34, forward Euler) to be stable; got max(gamma) = "
                f"{float(np.max(self.gamma))!r} with dt = {self.context.dt!r} s: valid "
                f"gamma < {2.0 / self.context.dt:g}")
        self.lam = positive_gain("lam", lam)
        self.theta_min = positive_gains("theta_min", theta_min, 2)
        if np.any(self.theta_hat0[:2] < self.theta_min):
            raise ValueError(f"theta_hat[0:2] = {self.theta_hat0[:2]} must be >= theta_min "
                             f"= {self.theta_min}")
        self._decay, self._input_gain = hold_gains(self.lam, self.context.dt)
        # filters F(.) of [u_ref, omega_ref, u, omega, -omega^2, u omega]; previous
        # samples of [u, omega, -omega^2, u omega]; the estimate
        self.memory = BatchMemory(filters=np.zeros(6), previous=np.zeros(4),
                                  theta_hat=self.theta_hat0)

    @property
    def theta_hat(self) -> np.ndarray:
        """The current estimates, shape ``(n_envs, 6)`` (``(0, 6)`` before any update)."""
        return self.memory["theta_hat"].copy()

    def reset(self) -> None:
        """Forget every env."""
        self.memory.clear()

    @staticmethod
    def _signals(fields: Fields) -> np.ndarray:
        u, omega = fields["velocity"].T
        return nonlinear_signals(u, omega)

    def regressor(self) -> tuple[np.ndarray, np.ndarray]:
        """``(z, Phi^T)`` of eq. 27 at the last update: shapes ``(n, 2)`` and ``(n, 2, 6)``."""
        f, now = self.memory["filters"], self.memory["previous"]
        phi_t = filtered_regressor(now, f[:, 2:], self.lam)  # eq. 27
        return f[:, 0:2].copy(), phi_t

    def update(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        """One control period: filter the last period's data and apply eq. 34.

        ``fresh`` marks the envs whose memory was just (re)initialised: for them this
        observation is the first sample, nothing is filtered yet. Returns theta_hat
        ``(n_envs, 6)``.
        """
        mem = self.memory
        now = self._signals(fields)
        go = ~fresh
        if go.any():
            held = np.concatenate(
                [fields["last_command"][go], 0.5 * (mem["previous"][go] + now[go])], axis=-1)
            mem["filters"][go] = self._decay * mem["filters"][go] + self._input_gain * held
        mem["previous"][:] = now
        if go.any():
            z, phi_t = self.regressor()
            error = z - np.einsum("nij,nj->ni", phi_t, mem["theta_hat"])
            eps = error / (1.0 + np.einsum("nij,nij->ni", phi_t, phi_t))  # eqs. 29, 31
            step = self.context.dt * self.gamma * np.einsum("nij,ni->nj", phi_t, eps)  # eq. 34
            theta = mem["theta_hat"] + np.where(go[:, None], step, 0.0)
            theta[:, :2] = np.maximum(theta[:, :2], self.theta_min)  # projection
            mem["theta_hat"] = theta
        return mem["theta_hat"]

    def observe(self, observation: ArrayLike,
                episode_start: ArrayLike | None = None) -> np.ndarray:
        """Run beside any policy: feed each observation (``(obs_dim,)`` or
        ``(n_envs, obs_dim)``) with the policy's ``episode_start``; returns theta_hat
        ``(n_envs, 6)`` (``(6,)`` for a single observation)."""
        obs, single = as_batch(observation, self.context.layout)
        fresh = self.memory.sync(episode_starts(episode_start, len(obs))).copy()
        theta = self.update(self.context.layout.split(obs), fresh).copy()
        return theta[0] if single else theta
