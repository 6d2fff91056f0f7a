"""The regressor form of eq. 1 (the paper's eqs. 25-27), written once for the on-line
estimator (:mod:`rowbot_baselines.estimator`, eq. 34) and the off-line identification
(:mod:`rowbot_env.identification.theta_from_log`).

Eq. 1 solved for the command is linear in theta (eq. 25)::

    nu_ref = phi^T theta,
    phi^T  = [[u_dot, 0, -omega^2, u, 0, 0], [0, omega_dot, 0, 0, u omega, omega]]

Filtered by ``1 / Lambda(s)`` with ``Lambda(s) = s + lambda`` (eqs. 26, 27) it needs no
derivative: ``s u / (s + lambda) = u - lambda u / (s + lambda)``, so only the filtered
values ``F(x) = x / (s + lambda)`` of the four signals ``u, omega, -omega^2, u omega``
(:func:`nonlinear_signals`) and the current ``u, omega`` are needed
(:func:`filtered_regressor`).

Discrete filters (period ``h``): the first-order filter ``x_dot = -lambda x + v`` has the
exact update ``x_{k+1} = a x_k + b0 v_k + b1 v_{k+1}`` with ``a = e^{-lambda h}`` for an
input held over the period (zero-order hold, the command: :func:`hold_gains`) or linear
over it (first-order hold, a sampled measurement: :func:`ramp_gains`).
"""

from __future__ import annotations

import math

import numpy as np

PARAMETER_ROWS: tuple[tuple[int, int, int], tuple[int, int, int]] = ((0, 2, 3), (1, 4, 5))
"""The parameters (0-based) in each row of phi^T: the u row holds theta1, theta3, theta4,
the omega row theta2, theta5, theta6 (disjoint supports)."""


def nonlinear_signals(u: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """``[u, omega, -omega^2, u omega]`` (last axis), the signals of eq. 25 that are
    filtered."""
    return np.stack([u, omega, -omega * omega, u * omega], axis=-1)


def filtered_regressor(now: np.ndarray, filtered: np.ndarray, lam: float) -> np.ndarray:
    """``Phi^T`` of eq. 27, shape ``(..., 2, 6)``, from the current ``[u, omega]``
    (``now[..., :2]``) and the filtered signals ``F(u), F(omega), F(-omega^2),
    F(u omega)`` (``filtered[..., :4]``, the order of :func:`nonlinear_signals`).

    With a cascade of first-order filters ``1 / (s + lambda)^n``, pass as ``now`` the
    signals filtered ``n - 1`` times and as ``filtered`` the same filtered ``n`` times.
    """
    phi_t = np.zeros((*filtered.shape[:-1], 2, 6))
    phi_t[..., 0, 0] = now[..., 0] - lam * filtered[..., 0]  # s u / Lambda
    phi_t[..., 0, 2] = filtered[..., 2]  # -omega^2 / Lambda
    phi_t[..., 0, 3] = filtered[..., 0]  # u / Lambda
    phi_t[..., 1, 1] = now[..., 1] - lam * filtered[..., 1]  # s omega / Lambda
    phi_t[..., 1, 4] = filtered[..., 3]  # u omega / Lambda
    phi_t[..., 1, 5] = filtered[..., 1]  # omega / Lambda
    return phi_t


def hold_gains(lam: float, h: float) -> tuple[float, float]:
    """``(a, b)`` of ``x_{k+1} = a x_k + b v_k``: the exact step of ``1 / (s + lambda)``
    over a period ``h`` with the input ``v_k`` held (zero-order hold)."""
    a = math.exp(-lam * h)
    return a, (1.0 - a) / lam


def late_hold_gains(lam: float, h: float, fraction: float) -> tuple[float, float, float]:
    """``(a, b_early, b_late)`` of ``x_{k+1} = a x_k + b_early v_{k-1} + b_late v_k``: the
    exact step of ``1 / (s + lambda)`` over a period ``h`` when the held input changes
    from ``v_{k-1}`` to ``v_k`` a ``fraction`` (in [0, 1)) of the period late (a command
    delayed by a part of a period)."""
    a, _ = hold_gains(lam, h)
    late = math.exp(-lam * h * (1.0 - fraction))
    return a, (late - a) / lam, (1.0 - late) / lam


def ramp_gains(lam: float, h: float) -> tuple[float, float, float]:
    """``(a, b0, b1)`` of ``x_{k+1} = a x_k + b0 v_k + b1 v_{k+1}``: the exact step of
    ``1 / (s + lambda)`` over a period ``h`` with the input linear from ``v_k`` to
    ``v_{k+1}`` (first-order hold)."""
    a, g = hold_gains(lam, h)
    b1 = g - (1.0 - a) / (lam * lam * h) + a / lam
    return a, g - b1, b1
