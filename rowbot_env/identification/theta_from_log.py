"""theta1..theta6 of eq. 1 from a logged run, by least squares on the regressor form
(eqs. 25-27): :func:`identify`.

Method
------
Both sides of ``nu_ref = phi^T theta`` (eq. 25) are filtered by ``1 / Lambda(s)``
(eq. 26), here ``Lambda(s) = (s + lambda)^n``: a cascade of ``n`` first-order filters
like the paper's ``s + lambda``. Filtering needs no derivative of the measurements
(``s u / Lambda`` is formed from filtered values, :mod:`.regressor_form`). With ``n = 2``
(the default) ``s / Lambda(s)`` is strictly proper, so the noise of the measured ``u``
and ``omega`` is attenuated in the acceleration columns too; with the paper's ``n = 1``
it passes into them unfiltered, which biases least squares (errors in the regressor).

The two rows of eq. 27 have disjoint parameters (theta1, theta3, theta4 in the ``u``
row, theta2, theta5, theta6 in the ``omega`` row), so each row is a separate least
squares problem ``z_i = Phi_i^T theta_i`` over the samples.

* Start: the filters start in the steady state of the first sample, and the first
  ``(n + 4) / lambda`` seconds are left out of the fit (their filtered values still
  carry the start).
* Command delay: the commands are applied ``delay`` seconds late (any fraction of a
  period: the held command's change inside a period is filtered exactly). Default
  ``"auto"``: the whole periods up to ``max_delay`` are tried, then steps of
  1/:data:`DELAY_STEPS` period around the best, keeping the smallest normalised
  residual. The delay found is the lag of the measured response behind the logged
  command: it includes the lag of the velocity measurement (a mean over a period, as
  encoder counts give, lags half a period).
* Command limits: with ``command_limit`` the logged commands are clipped to it (what
  the motor controller applies). A log whose commands sit at their limit (default: the
  largest magnitude in the log) in at least :data:`SATURATED_FRACTION` of the samples is
  refused: it excites nothing.
* Identifiability: on each row the columns of ``Phi`` are scaled to unit norm and the
  variance inflation factor ``VIF_j = [(Phi_s Phi_s^T)^{-1}]_jj`` of each parameter is
  computed (``1 / (1 - R_j^2)``, ``R_j`` how well its column is explained by the others):
  how ill-conditioned the information matrix of eq. 35 is *for that parameter*. A
  parameter with ``VIF > max_vif`` (or an empty column) is reported not identifiable,
  fixed at its ``prior`` value and the others are fitted again without it. The
  eigenvalue ratio ``min/max`` of each row's information matrix ``sum Phi Phi^T / N``
  (eq. 35) is reported too.
* Standard errors: the residuals of filtered equations are correlated over about
  ``n / lambda`` seconds, so the covariance is the Newey-West (Bartlett kernel)
  heteroskedasticity and autocorrelation consistent estimate with ``4 n / (lambda h)``
  lags, not the white-noise ``sigma^2 (X^T X)^{-1}``. Intervals are ``theta_i +- z
  SE_i`` with ``z`` the normal quantile of ``confidence``.

What eq. 1 does not hold is not modelled: acceleration saturation of the motor
controller, wheel slip (the ``delta`` of eq. 3). Leave such parts out of the log.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rowbot_env.identification.regressor_form import (
    PARAMETER_ROWS,
    filtered_regressor,
    late_hold_gains,
    nonlinear_signals,
    ramp_gains,
)
from rowbot_env.identification.robot_log import LogError, LogSource, read_log
from rowbot_env.simulation.model import THETA_PRESETS
from rowbot_env.validation import float_vector, integer, positive_float

SATURATED_FRACTION = 0.9
"""A log whose commands are at their limit in at least this fraction of samples is
refused."""
MIN_FIT_SAMPLES = 100
"""Fewest samples left for the fit once the start is left out."""
DELAY_STEPS = 8
"""The delay search's resolution: a period / DELAY_STEPS around the best whole period."""
MIN_FIT_SECONDS = 5.0
"""Shortest duration [s] left for the fit once the start is left out."""
PARAMETER_UNITS: tuple[str, ...] = ("s", "s", "s m/rad^2", "-", "s/m", "-")
"""Units of theta1..theta6."""


def _z_quantile(confidence: float) -> float:
    """The two-sided normal quantile, e.g. 1.96 for 0.95 (bisection on erf)."""
    lo, hi = 0.0, 10.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if math.erf(mid / math.sqrt(2.0)) < confidence:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class ThetaEstimate:
    """The result of :func:`identify`.

    ``theta`` holds six numbers ready for ``gym.make(..., theta=...)`` and the
    controllers' ``theta_hat``: the least-squares values of the identifiable parameters
    and the ``prior`` values of the others. ``identifiable[i]`` says which;
    ``std_error`` and ``interval`` are NaN where a parameter is not identifiable.
    """

    theta: tuple[float, ...]
    std_error: tuple[float, ...]
    interval: tuple[tuple[float, float], ...]
    identifiable: tuple[bool, ...]
    vif: tuple[float, ...]
    confidence: float
    delay: float
    period: float
    samples: int
    resampled: bool
    eigenvalue_ratio: tuple[float, float]
    residual_rms: tuple[float, float]
    notes: tuple[str, ...] = field(default=())

    def report(self) -> str:
        """A table of theta with intervals, and the fit's facts."""
        pct = f"{100 * self.confidence:g} %"
        lines = [f"theta of eq. 1 from {self.samples} samples (period {self.period:.4g} s"
                 f"{', resampled' if self.resampled else ''}), command delay "
                 f"{self.delay:.4g} s",
                 f"{'':8}{'estimate':>12}{'std error':>12}   {pct + ' interval':<26}"
                 f"{'VIF':>9}  unit"]
        for i in range(6):
            name = f"theta{i + 1}"
            unit = PARAMETER_UNITS[i]
            if self.identifiable[i]:
                lo, hi = self.interval[i]
                lines.append(f"{name:8}{self.theta[i]:12.5g}{self.std_error[i]:12.3g}   "
                             f"[{lo:.5g}, {hi:.5g}]".ljust(62)
                             + f"{self.vif[i]:9.3g}  {unit}")
            else:
                lines.append(f"{name:8}{'not identifiable from this log':<50}"
                             f"{self.vif[i]:9.3g}  (the fit fixes it at the prior "
                             f"{self.theta[i]:g})")
        lines.append(f"information matrix (eq. 35) eigenvalue ratio min/max: u row "
                     f"{self.eigenvalue_ratio[0]:.3g}, omega row {self.eigenvalue_ratio[1]:.3g}")
        lines.append(f"residual RMS: u row {self.residual_rms[0]:.3g} m/s, omega row "
                     f"{self.residual_rms[1]:.3g} rad/s (filtered)")
        lines.extend(self.notes)
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.report()


def _first_order(x: np.ndarray, a: float, b0: float, b1: float) -> np.ndarray:
    """``y_k = a y_{k-1} + b0 x_{k-1} + b1 x_k`` on a 1-D series, started in the steady
    state of ``x_0`` (``y_0 = x_0 (b0 + b1) / (1 - a)``)."""
    values = x.tolist()
    out = [0.0] * len(values)
    y = values[0] * (b0 + b1) / (1.0 - a)
    previous = values[0]
    for k, v in enumerate(values):
        if k:
            y = a * y + b0 * previous + b1 * v
        out[k] = y
        previous = v
    return np.array(out)


def _measured_filters(u: np.ndarray, omega: np.ndarray, lam: float, h: float,
                      order: int) -> tuple[np.ndarray, np.ndarray]:
    """``(F^{n-1}(s), F^n(s))``, ``s`` the signals of eq. 25 ``(T, 4)``, the samples
    joined linearly (first-order hold)."""
    a, b0, b1 = ramp_gains(lam, h)
    current = nonlinear_signals(u, omega)
    previous = current
    for _ in range(order):
        previous = current
        current = np.stack([_first_order(c, a, b0, b1) for c in current.T], axis=-1)
    return previous, current


def _command_filter(command: np.ndarray, delay: float, lam: float, h: float,
                    order: int) -> np.ndarray:
    """``F^n(command)`` ``(T, 2)`` of the held commands applied ``delay`` seconds late."""
    whole = int(math.floor(delay / h + 1e-9))
    fraction = max(0.0, delay / h - whole)
    # row k's command is held over [t_k, t_k+1): it enters the filter's step to row k+1
    shift = whole + 1
    shifted = np.concatenate([np.repeat(command[:1], shift, axis=0),
                              command[:len(command) - shift]])
    a, early, late = late_hold_gains(lam, h, fraction)
    z = np.stack([_first_order(c, a, early, late) for c in shifted.T], axis=-1)
    ra, r0, r1 = ramp_gains(lam, h)
    for _ in range(order - 1):
        z = np.stack([_first_order(c, ra, r0, r1) for c in z.T], axis=-1)
    return z


def _newey_west(x: np.ndarray, r: np.ndarray, lags: int) -> np.ndarray:
    """``sum_l w_l sum_k (x_k r_k)(x_{k-l} r_{k-l})^T`` with Bartlett weights."""
    g = x * r[:, None]
    s = g.T @ g
    for lag in range(1, min(lags, len(g) - 1) + 1):
        c = g[lag:].T @ g[:-lag]
        s += (1.0 - lag / (lags + 1.0)) * (c + c.T)
    return s


def _vif(x: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(x, axis=0)
    xs = x / norms
    return np.diag(np.linalg.inv(xs.T @ xs))


def _fit_row(x: np.ndarray, y: np.ndarray, prior: np.ndarray, max_vif: float,
             lags: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Least squares on one row: ``(theta, se, identifiable, vif, residual)``, the
    parameters that are not identifiable fixed at ``prior``."""
    m = x.shape[1]
    free = np.ones(m, dtype=bool)
    vif_report = np.full(m, np.inf)
    norms = np.linalg.norm(x, axis=0)
    free &= norms > 1e-12 * max(float(np.max(norms)), 1e-300)
    while free.any():
        cols = np.flatnonzero(free)
        with np.errstate(divide="ignore", invalid="ignore"):
            try:
                v = _vif(x[:, cols])
            except np.linalg.LinAlgError:
                v = np.full(len(cols), np.inf)
        v = np.where(np.isfinite(v) & (v > 0), v, np.inf)
        vif_report[cols] = v
        worst = int(np.argmax(v))
        if v[worst] <= max_vif:
            break
        free[cols[worst]] = False
    theta = prior.astype(np.float64).copy()
    se = np.full(m, np.nan)
    fixed = ~free
    target = y - x[:, fixed] @ prior[fixed]
    cols = np.flatnonzero(free)
    if len(cols):
        xf = x[:, cols]
        sol, *_ = np.linalg.lstsq(xf, target, rcond=None)
        theta[cols] = sol
        resid = target - xf @ sol
        bread = np.linalg.inv(xf.T @ xf)
        cov = bread @ _newey_west(xf, resid, lags) @ bread
        se[cols] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    else:
        resid = target
    return theta, se, free, vif_report, resid


def _commands(log_u_ref: np.ndarray, log_w_ref: np.ndarray,
              command_limit: tuple[float, float] | None, source: str) -> np.ndarray:
    command = np.stack([log_u_ref, log_w_ref], axis=-1)
    if command_limit is not None:
        command = np.clip(command, -np.array(command_limit), np.array(command_limit))
    limit = (np.array(command_limit) if command_limit is not None
             else np.max(np.abs(command), axis=0))
    for i, name in enumerate(("u_ref", "omega_ref")):
        if limit[i] == 0.0:
            continue
        at_limit = float(np.mean(np.abs(command[:, i]) >= (1.0 - 1e-6) * limit[i]))
        if at_limit >= SATURATED_FRACTION:
            raise LogError(
                f"{source}: saturated throughout: {name} is at its limit "
                f"+-{limit[i]:g} in {100 * at_limit:.0f} % of the samples (at most "
                f"{100 * SATURATED_FRACTION:g} % is accepted); a command pinned at a limit "
                f"excites nothing: log a run whose commands vary inside the limits")
    return command


def identify(
    log: LogSource,
    *,
    lam: float = 5.0,
    filter_order: int = 2,
    delay: float | str = "auto",
    max_delay: float = 0.2,
    command_limit: Sequence[float] | None = None,
    prior: str | Sequence[float] = "paper_initial_estimate",
    max_vif: float = 10.0,
    confidence: float = 0.95,
) -> ThetaEstimate:
    """theta1..theta6 of eq. 1 from a log (see the module docstring for the method and
    :mod:`rowbot_env.identification.robot_log` for the log format).

    Arguments:
        log: the path of a CSV log, a mapping of its columns, or a ``RobotLog``.
        lam: lambda [1/s] of the filters ``Lambda(s) = (s + lambda)^n``, > 0; about the
            bandwidth of the robot's speed loops or a few times it.
        filter_order: ``n``, 1 (the paper's eq. 27) to 4.
        delay: the command delay [s], or ``"auto"``.
        max_delay: the longest delay [s] ``"auto"`` tries.
        command_limit: ``(|u_ref| max [m/s], |omega_ref| max [rad/s])`` of the motor
            controller, or ``None`` (the commands are taken as applied).
        prior: the values given to parameters that are not identifiable (6 numbers or a
            preset name; default the paper's theta_hat_0 = [1, 1, 0, 1, 0, 1]).
        max_vif: the variance inflation factor past which a parameter is not
            identifiable; 10, the usual bound on collinearity in regression: its
            column is 90 % explained by the others.
        confidence: of the intervals, in (0, 1).

    Raises :class:`LogError` (a ``ValueError``) for a log that cannot be used, naming the
    problem, and ``ValueError`` for a bad argument.
    """
    lam = positive_float("lam", lam)
    order = integer("filter_order", filter_order, 1, 4)
    max_delay = positive_float("max_delay", max_delay, allow_zero=True)
    max_vif = positive_float("max_vif", max_vif)
    confidence = positive_float("confidence", confidence)
    if not confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    prior_theta = np.array(THETA_PRESETS[prior] if isinstance(prior, str) and prior in
                           THETA_PRESETS else float_vector("prior", prior, 6))
    limit = None
    if command_limit is not None:
        limit_values = float_vector("command_limit", command_limit, 2)
        limit = (positive_float("command_limit[0]", limit_values[0]),
                 positive_float("command_limit[1]", limit_values[1]))
    data = read_log(log)
    h = data.period
    command = _commands(data.u_ref, data.omega_ref, limit, data.source)
    start = int(math.ceil((order + 4) / (lam * h)))
    used = len(data) - start
    if used < MIN_FIT_SAMPLES or used * h < MIN_FIT_SECONDS:
        raise LogError(
            f"{data.source}: too short: {data.duration:.3g} s ({len(data)} samples); the "
            f"first {start * h:.3g} s settle the filters and the fit needs at least "
            f"{MIN_FIT_SAMPLES} samples and {MIN_FIT_SECONDS:g} s after them")
    previous, current = _measured_filters(data.u, data.omega, lam, h, order)
    phi_t = filtered_regressor(previous[start:], current[start:], lam)
    rows = [np.array(r) for r in PARAMETER_ROWS]
    columns = [phi_t[:, i, params] for i, params in enumerate(rows)]

    def cost(d: float) -> float:
        z = _command_filter(command, d, lam, h, order)[start:]
        total = 0.0
        for i, x in enumerate(columns):
            sol, *_ = np.linalg.lstsq(x, z[:, i], rcond=None)
            total += float(np.sum((z[:, i] - x @ sol) ** 2) / max(float(z[:, i] @ z[:, i]),
                                                                  1e-300))
        return total

    notes = []
    if delay == "auto":
        whole = range(0, min(int(math.floor(max_delay / h + 1e-9)), used // 2) + 1)
        best_whole = min(whole, key=lambda m: cost(m * h))
        fine = [d for d in (h * (best_whole + j / DELAY_STEPS)
                            for j in range(-DELAY_STEPS + 1, DELAY_STEPS))
                if 0.0 <= d <= max_delay + 1e-12]
        found = min(fine, key=cost)
        if found >= max_delay - h / DELAY_STEPS and max_delay > 0:
            notes.append(f"note: the delay found is the longest tried ({found:.3g} s): "
                         f"raise max_delay")
    else:
        if isinstance(delay, str):
            raise ValueError(f"delay must be a number of seconds >= 0 or 'auto', got {delay!r}")
        found = positive_float("delay", delay, allow_zero=True)
    z = _command_filter(command, found, lam, h, order)[start:]
    lags = int(math.ceil(4 * order / (lam * h)))
    theta = prior_theta.copy()
    se = np.full(6, np.nan)
    free = np.zeros(6, dtype=bool)
    vif = np.full(6, np.inf)
    ratios, rms = [], []
    for i, (params, x) in enumerate(zip(rows, columns)):
        th, s_e, f, v, resid = _fit_row(x, z[:, i], prior_theta[params], max_vif, lags)
        theta[params], se[params], free[params], vif[params] = th, s_e, f, v
        eig = np.linalg.eigvalsh(x.T @ x / len(x))
        ratios.append(float(eig[0] / eig[-1]) if eig[-1] > 0 else 0.0)
        rms.append(float(np.sqrt(np.mean(resid * resid))))
    zq = _z_quantile(confidence)
    if not free.all():
        fixed = ", ".join(f"theta{i + 1}" for i in np.flatnonzero(~free))
        notes.append(f"note: the intervals of the others hold for {fixed} at the prior: "
                     f"if it is not, their values carry its error")
    for i in (0, 1):
        if free[i] and theta[i] <= 0.0:
            notes.append(f"warning: theta{i + 1} = {theta[i]:.4g} <= 0 is not a robot "
                         f"(eq. 1 divides by it): the log does not fit eq. 1")
    return ThetaEstimate(
        theta=tuple(float(v) for v in theta),
        std_error=tuple(float(v) for v in se),
        interval=tuple((float(theta[i] - zq * se[i]), float(theta[i] + zq * se[i]))
                       for i in range(6)),
        identifiable=tuple(bool(v) for v in free),
        vif=tuple(float(v) for v in vif),
        confidence=confidence,
        delay=found,
        samples=len(z),
        period=h,
        resampled=data.resampled,
        eigenvalue_ratio=(ratios[0], ratios[1]),
        residual_rms=(rms[0], rms[1]),
        notes=tuple(notes),
    )

