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
    Num,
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
        self._dt_gamma: list[float] = (self.context.dt * self.gamma).tolist()
        self._theta_min: tuple[float, float] = (float(self.theta_min[0]),
                                                float(self.theta_min[1]))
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

    def _step(self, filters: Sequence[Num], previous: Sequence[Num], now: Sequence[Num],
              command: Sequence[Num], theta: Sequence[Num]
              ) -> tuple[list[Num], list[Num]]:
        """One control period of eqs. 27-34 on components (Python floats for one env,
        columns for a batch): ``filters`` (6), ``previous`` and ``now`` samples of
        :func:`nonlinear_signals` (4), the applied ``command`` (2) and ``theta`` (6).
        Returns the new filters and theta_hat before the projection.

        ``Phi^T`` of eq. 27 (:func:`filtered_regressor`) has three non-zero entries per
        row; the sums over them are taken in the order ``np.einsum`` takes them on
        x86-64 with AVX2 (rows (0, 2, 3) and (1, 5, 4)), the order of the einsum
        formulation this replaces, so its numbers are unchanged.
        """
        decay, gain, x, p, q = self._decay, self._input_gain, filters, previous, now
        # the filters' zero-order-hold step; the signals held at their period's mean
        f = [decay * x[0] + gain * command[0], decay * x[1] + gain * command[1],
             decay * x[2] + gain * (0.5 * (p[0] + q[0])),
             decay * x[3] + gain * (0.5 * (p[1] + q[1])),
             decay * x[4] + gain * (0.5 * (p[2] + q[2])),
             decay * x[5] + gain * (0.5 * (p[3] + q[3]))]
        lam = self.lam
        p00, p02, p03 = now[0] - lam * f[2], f[4], f[2]  # Phi^T row 1 (eq. 27)
        p11, p14, p15 = now[1] - lam * f[3], f[5], f[3]  # row 2
        t = theta
        error_0 = f[0] - (p00 * t[0] + p02 * t[2] + p03 * t[3])  # z - Phi^T theta_hat
        error_1 = f[1] - (p11 * t[1] + p15 * t[5] + p14 * t[4])
        eps_0 = error_0 / (1.0 + (p00 * p00 + p02 * p02 + p03 * p03))  # eqs. 29, 31
        eps_1 = error_1 / (1.0 + (p11 * p11 + p15 * p15 + p14 * p14))
        g = self._dt_gamma  # eq. 34, forward Euler: dt Gamma Phi eps
        return f, [t[0] + g[0] * (p00 * eps_0), t[1] + g[1] * (p11 * eps_1),
                   t[2] + g[2] * (p02 * eps_0), t[3] + g[3] * (p03 * eps_0),
                   t[4] + g[4] * (p14 * eps_1), t[5] + g[5] * (p15 * eps_1)]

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
            filters, theta = self._step(list(mem["filters"].T), list(mem["previous"].T),
                                        list(now.T), list(fields["last_command"].T),
                                        list(mem["theta_hat"].T))
            theta[0] = np.maximum(theta[0], self.theta_min[0])  # projection
            theta[1] = np.maximum(theta[1], self.theta_min[1])
            keep = fresh[:, None]
            mem["filters"] = np.where(keep, mem["filters"], np.stack(filters, axis=-1))
            mem["theta_hat"] = np.where(keep, mem["theta_hat"], np.stack(theta, axis=-1))
        mem["previous"][:] = now
        return mem["theta_hat"]

    def update_one(self, u: float, omega: float, command: Sequence[float],
                   fresh: bool) -> list[float]:
        """:meth:`update` for a batch of one env, on Python floats: its measured ``u``,
        ``omega`` and the applied ``command`` (obs ``last_command``); returns theta_hat
        (6 floats). The same numbers as :meth:`update` bit for bit."""
        mem = self.memory
        now = [u, omega, -omega * omega, u * omega]  # nonlinear_signals
        if fresh:
            mem["previous"][0] = now
            return mem["theta_hat"][0].tolist()
        filters, theta = self._step(mem["filters"][0].tolist(), mem["previous"][0].tolist(),
                                    now, command, mem["theta_hat"][0].tolist())
        low_1, low_2 = self._theta_min
        theta[0], theta[1] = max(theta[0], low_1), max(theta[1], low_2)  # projection
        mem["filters"][0], mem["previous"][0], mem["theta_hat"][0] = filters, now, theta
        return theta

    def observe(self, observation: ArrayLike,
                episode_start: ArrayLike | None = None) -> np.ndarray:
        """Run beside any policy: feed each observation (``(obs_dim,)`` or
        ``(n_envs, obs_dim)``) with the policy's ``episode_start``; returns theta_hat
        ``(n_envs, 6)`` (``(6,)`` for a single observation)."""
        obs, single = as_batch(observation, self.context.layout)
        fresh = self.memory.sync(episode_starts(episode_start, len(obs))).copy()
        theta = self.update(self.context.layout.split(obs), fresh).copy()
        return theta[0] if single else theta
