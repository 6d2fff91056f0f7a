"""The direct model reference adaptive controller of Table I with the leakage of eq. 56
(the paper's sec. III-E), for u and for omega.

Plant, linearised and decoupled (eq. 37): ``u_dot = a u + b u_ref``, ``omega_dot = c omega
+ d omega_ref`` with unknown a, b, c, d and, for this robot, ``sgn(b) = sgn(d) = +1``
(eq. 1: ``b = 1/theta_1 > 0``, ``d = 1/theta_2 > 0``). Reference models (eq. 38), driven by
the kinematic controller's ``nu_ref^c`` (eq. 8)::

    u_m_dot = -a_m u_m + b_m u_ref^c,   omega_m_dot = -c_m omega_m + d_m omega_ref^c

Control laws and adaptation (Table I, eq. 43) with leakage (eq. 56)::

    u_ref     = -k_u u + l_u u_ref^c,                e_u = u - u_m
    k_u_dot   =  gamma_1 e_u u          - alpha (k_u - k_u(0))
    l_u_dot   = -gamma_2 e_u u_ref^c    - beta  (l_u - l_u(0))
    (and the same for omega with gamma_3, gamma_4, e_omega = omega - omega_m)

Leakage: eq. 56 writes it on the gain errors ``k_tilde = k - k*``, which cannot be
implemented since ``k*`` (eq. 42) depends on the unknown a, b. We leak toward the
initial gains (the fixed sigma-modification of Ioannou & Sun [9], ch. 8, in its form
with a prior estimate ``theta_0``: ``-sigma (theta - theta_0)``): the initial gains are
the designer's prior guess of ``k*, l*``; the gains stay in a ball around them of
radius ``~ gamma |e phi| / alpha`` (bounded, as eqs. 54-56 intend); and, unlike leakage
toward zero, it does not pull ``l_u`` (the feed-forward of the reference) toward 0,
which would bias the closed-loop gain and leave a steady error to the reference model.
The price of either choice is a small bias: ``e`` no longer tends to exactly 0.

Discretisation at the control period dt: the reference models are integrated exactly for
``nu_ref^c`` held over the period (zero-order hold), ``x_m <- e^{-a_m dt} x_m + b_m (1 -
e^{-a_m dt}) / a_m nu_ref^c``; the gains by forward Euler. At an episode start the
reference models start at the measured velocities (``e = 0``) and the gains at their
initial values.

Ideal gains (eq. 42). For eq. 1 linearised at a speed ``u0`` (dropping ``theta_3 omega^2``),
``a = -theta_4/theta_1``, ``b = 1/theta_1``, ``c = -(theta_6 + theta_5 u0)/theta_2``,
``d = 1/theta_2``, so ``k_u* = (a + a_m)/b = a_m theta_1 - theta_4``, ``l_u* = b_m/b = b_m
theta_1``, ``k_omega* = c_m theta_2 - theta_6 - theta_5 u0``, ``l_omega* = d_m theta_2``
(:func:`ideal_gains`).

Why the defaults are what they are (the designer's choice for this plant; measured with
``scripts/tune_baselines.py`` and ``tests/test_baselines.py``):

* Reference models ``a_m = b_m = c_m = d_m = 8 1/s`` (time constant 0.125 s, unit DC
  gain). MRAC has no feed-forward of ``d nu_ref^c / dt`` (unlike eq. 14), so the
  reference model's lag *is* its tracking error: with the gains held at eq. 42's values
  the settled error is 3.3 cm at a_m = 2-4 1/s and 1.0-1.2 cm at 8-10 1/s. The upper
  bound is the sampling: the loop is closed every dt = 0.05 s, and ``a_m dt = 0.4`` keeps
  the sampling rate about 16 times the model bandwidth (the rule of thumb asks 10-30).
  Both channels get the same bandwidth: the yaw plant (pole theta_6/theta_2 = 2.25 1/s)
  can be made that fast with a gain ``d k_omega`` of a few.
* Initial gains: eq. 42 for the designer's prior model, the paper's theta_hat_0 =
  [1, 1, 0, 1, 0, 1] (the same prior the adaptive dynamic controller starts from), i.e.
  ``(7, 8, 7, 8)``. Adaptation then only corrects the prior. The paper's gains start at
  0.5 (Fig. 5); with reference models of 20 and 12 1/s (the first study's setting,
  :data:`PAPER_START_GAINS`) eq. 42 asks for gains of 19-20 and 4-5, forty times the
  start, and the gains adapt toward them far too slowly: the setting leaves a 6 cm
  settled error, set by the low gains, not by the plant's nonlinear terms (it is the same
  on a plant with theta_3 = theta_5 = 0, where eq. 37 is exact) nor by the acceleration
  caps (the same on every preset).
* Adaptation gains ``gamma = 5`` (all four): on the figure eight k_omega then moves by
  about 0.1 per lap (7 -> 6.4 in 120 s); with 20 the loop lost the reference within
  120 s on the linear plant of the tests (seed 0); 1 scores the same on the tuning grid
  (within 0.1 mm) but adapts five times more slowly where excitation allows.
* Leakage ``alpha = beta = 0.01 1/s`` (eq. 56, "<< 1"): a 100 s pull toward the prior,
  which bounds the drift of the weakly excited gain directions (see below) without
  fighting the adaptation of the excited ones.
* Kinematic gains ``k = 1, l = 0.2`` (eq. 8): the best with these reference models on the
  tuning grid; no failure from seeds 0-39 of the study's starts on slow or fast (the
  first study's setting failed from 2 of them on slow).

Excitation (eq. 35 for the gains): on the figure eight the references vary at 0.3-0.6
rad/s, far below the model bandwidth, so the error ``e`` depends almost only on the
closed-loop DC gain ``b l / (b k - a)``, which adapts; the pole ``b k - a`` is hardly
excited, and the gains move along it very slowly. Under a reference with content near
the model bandwidth (a square wave) both converge to eq. 42's values
(``tests/test_baselines.py``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from .base import (
    BaselineController,
    BatchMemory,
    ControllerContext,
    Fields,
    Num,
    positive_gain,
)
from .dynamic import PAPER_THETA_HAT0
from .kinematic import KinematicController
from rowbot_env.simulation.model import resolve_theta
from rowbot_env.validation import float_vector

PAPER_START_GAINS: dict[str, Any] = {
    "a_m": 20.0, "b_m": 20.0, "c_m": 12.0, "d_m": 12.0,
    "gamma_1": 10.0, "gamma_2": 10.0, "gamma_3": 10.0, "gamma_4": 10.0,
    "alpha": 0.01, "beta": 0.01, "initial_gains": (0.5, 0.5, 0.5, 0.5),
    "k_x": 0.5, "k_y": 0.5, "l_x": 0.1, "l_y": 0.1,
}
"""The first study's setting (the defaults before the designer-tuned ones): gains from
0.5 as in the paper's Fig. 5, reference models of 20 and 12 1/s. Reachable as
``rowbot_baselines.make("mrac", env, **PAPER_START_GAINS)``. It settles at about 6 cm on the
figure eight because the gains stay far below eq. 42's values (module docstring)."""


def ideal_gains(theta: Sequence[float], a_m: float, b_m: float, c_m: float, d_m: float,
                u0: float = 0.0) -> np.ndarray:
    """Eq. 42, ``(k_u*, l_u*, k_omega*, l_omega*)``, for eq. 1 with parameters ``theta``
    linearised at the forward speed ``u0`` [m/s] (the ``theta_3 omega^2`` term dropped):
    ``a = -theta_4/theta_1``, ``b = 1/theta_1``, ``c = -(theta_6 + theta_5 u0)/theta_2``,
    ``d = 1/theta_2``."""
    th = float_vector("theta", theta, 6)
    for name, value in (("theta[0]", th[0]), ("theta[1]", th[1])):
        if not value > 0.0:
            raise ValueError(f"{name} (an inertia, eq. 1) must be > 0 for eq. 42, got {value!r}")
    g = {k: positive_gain(k, v) for k, v in {"a_m": a_m, "b_m": b_m, "c_m": c_m,
                                              "d_m": d_m}.items()}
    return np.array([g["a_m"] * th[0] - th[3], g["b_m"] * th[0],
                     g["c_m"] * th[1] - th[5] - th[4] * float(u0), g["d_m"] * th[1]])


def _gain_property(key: str, column: int, doc: str) -> property:
    """A read-only view of one column of the gain memory (copied)."""
    return property(lambda self: self.memory[key][:, column].copy(), doc=doc)


class MRACController(BaselineController):
    """Table I + eq. 56 as a policy.

    Arguments:
        context: the environment's declared configuration.
        a_m, b_m: reference model of u (eq. 38) [1/s], > 0 (``a_m = b_m``: unit DC gain).
        c_m, d_m: reference model of omega [1/s], > 0.
        gamma_1, gamma_2, gamma_3, gamma_4: adaptation gains of k_u, l_u, k_omega,
            l_omega, > 0.
        alpha, beta: leakage on the k and l gains (eq. 56) [1/s], ``0 < alpha, beta << 1``.
        initial_gains: ``(k_u, l_u, k_omega, l_omega)`` at an episode start; ``None``
            (default): eq. 42 for the prior model ``theta_prior`` (:func:`ideal_gains`).
        theta_prior: the designer's prior θ (6 numbers or a preset name) that sets the
            initial gains when ``initial_gains`` is ``None``; default the paper's
            theta_hat_0 = [1, 1, 0, 1, 0, 1].
        **kinematic_gains: ``k_x, k_y, l_x, l_y`` of eq. 8.

    The first study's setting (gains from 0.5): ``**PAPER_START_GAINS``.
    """

    name = "mrac"
    parts = (KinematicController,)
    part_defaults: ClassVar[Mapping[str, Any]] = {  # eq. 8 gains, scripts/tune_baselines.py
        "k_x": 1.0,  # scripts/tune_baselines.py: slow, episode RMS 0.0338 m (lap 2 0.0119)
        "k_y": 1.0,  # k_x = k_y on the grid; every k = 0.5 point is worse (>= 0.0386 m)
        "l_x": 0.2,  # scripts/tune_baselines.py: 0.0338 m (l = 0.1: >= 0.0345 m)
        "l_y": 0.2,  # l_x = l_y on the grid
    }

    def __init__(
        self,
        context: ControllerContext,
        *,
        # Designer's choice, reasons in the module docstring. scripts/tune_baselines.py,
        # slow: episode RMS 0.0338 m, lap 2 0.0119 m, the 6th of 96 points; the 5 better
        # ones (best 0.0331 m) have a_m = 10 1/s (a_m dt = 0.5, less sampling margin) or
        # gamma_u = 1 (within 0.0001 m). No failure from seeds 0-39 on slow or fast.
        a_m: float = 8.0,  # [1/s] a_m dt = 0.4: sampling ~16x the model bandwidth
        b_m: float = 8.0,  # = a_m (unit DC gain)
        c_m: float = 8.0,  # [1/s] same bandwidth for omega
        d_m: float = 8.0,  # = c_m (unit DC gain)
        gamma_1: float = 5.0,  # 20 loses the reference from some starts (module docstring)
        gamma_2: float = 5.0,
        gamma_3: float = 5.0,
        gamma_4: float = 5.0,
        alpha: float = 0.01,  # [1/s] "0 < alpha << 1" (eq. 56): a 100 s pull to the prior
        beta: float = 0.01,  # [1/s] "0 < beta << 1" (eq. 56)
        initial_gains: Sequence[float] | None = None,  # eq. 42 for theta_prior
        theta_prior: str | Sequence[float] | np.ndarray = PAPER_THETA_HAT0,
        **kinematic_gains: float,
    ) -> None:
        super().__init__(context)
        self.kinematic = KinematicController(context, **self.with_part_defaults(kinematic_gains))
        g = {k: positive_gain(k, v) for k, v in {
            "a_m": a_m, "b_m": b_m, "c_m": c_m, "d_m": d_m, "gamma_1": gamma_1,
            "gamma_2": gamma_2, "gamma_3": gamma_3, "gamma_4": gamma_4, "alpha": alpha,
            "beta": beta}.items()}
        # column 0: u, column 1: omega
        self.model_pole = np.array([g["a_m"], g["c_m"]])
        self.model_gain = np.array([g["b_m"], g["d_m"]])
        self.gamma_k = np.array([g["gamma_1"], g["gamma_3"]])
        self.gamma_l = np.array([g["gamma_2"], g["gamma_4"]])
        self.alpha, self.beta = g["alpha"], g["beta"]
        for name in ("alpha", "beta"):  # forward Euler of the leakage: dt * rate < 2
            if not context.dt * g[name] < 2.0:
                raise ValueError(
                    f"{name} must satisfy dt * {name} < 2 for the discretised leakage of eq. "
                    f"56 to be stable; got {name} = {g[name]!r} with dt = {context.dt!r} s: "
                    f"valid {name} < {2.0 / context.dt:g} (eq. 56 asks 0 < {name} << 1)")
        if initial_gains is None:
            prior = resolve_theta(theta_prior, name="theta_prior")
            initial_gains = tuple(ideal_gains(prior, a_m, b_m, c_m, d_m))
        k_u0, l_u0, k_omega0, l_omega0 = float_vector("initial_gains", initial_gains, 4)
        self.k0, self.l0 = np.array([k_u0, k_omega0]), np.array([l_u0, l_omega0])
        decay = np.exp(-self.model_pole * context.dt)
        self._decay = decay
        self._input_gain = self.model_gain * (1.0 - decay) / self.model_pole
        self.memory = BatchMemory(model=np.zeros(2), k=self.k0, l=self.l0)
        # per channel (u, omega), as Python floats, for act_one
        self._channels = [tuple(float(v[c]) for v in (
            self.gamma_k, self.gamma_l, self.k0, self.l0, self._decay, self._input_gain))
            for c in range(2)]

    def memories(self) -> tuple[BatchMemory, ...]:
        return (self.memory,)

    k_u = _gain_property("k", 0, "Gain k_u per env, shape ``(n_envs,)``.")
    l_u = _gain_property("l", 0, "Gain l_u per env, shape ``(n_envs,)``.")
    k_omega = _gain_property("k", 1, "Gain k_omega per env, shape ``(n_envs,)``.")
    l_omega = _gain_property("l", 1, "Gain l_omega per env, shape ``(n_envs,)``.")

    @property
    def model_velocity(self) -> np.ndarray:
        """Reference-model outputs ``[u_m, omega_m]`` per env (for the next period)."""
        return self.memory["model"].copy()

    def act(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        return self.adapt(fields["velocity"], self.kinematic.reference(fields), fresh)

    def adapt(self, nu: np.ndarray, nu_c: np.ndarray, fresh: np.ndarray) -> np.ndarray:
        """One control period of Table I + eq. 56 given the measured ``nu = [u, omega]``
        and the reference ``nu_ref^c`` (shapes ``(n_envs, 2)``; ``fresh`` marks envs whose
        memory was just reset): adapt the gains, return ``nu_ref`` (eq. 43), advance the
        reference models. Usable on any plant (e.g. a linear one, in the tests)."""
        mem = self.memory
        mem["model"][fresh] = nu[fresh]
        command, mem["k"], mem["l"], mem["model"] = self._law(
            (self.gamma_k, self.gamma_l, self.k0, self.l0, self._decay, self._input_gain),
            mem["k"], mem["l"], mem["model"], nu, nu_c)
        return command

    def _law(self, gains: Sequence[Num], k_gain: Num, l_gain: Num, model: Num, nu: Num,
             nu_c: Num) -> tuple[Num, Num, Num, Num]:
        """Table I + eq. 56 for one period, written once for both paths: every argument
        a batch's ``(n_envs, 2)`` array (``gains`` of shape ``(2,)``) or one channel's
        Python float. Returns ``(nu_ref, k, l, model)``, the gains and the reference
        model advanced."""
        gamma_k, gamma_l, k0, l0, decay, input_gain = gains
        dt = self.context.dt
        error = nu - model  # e_u, e_omega (Table I); sgn(b) = sgn(d) = +1
        k_gain = k_gain + dt * (gamma_k * error * nu - self.alpha * (k_gain - k0))
        l_gain = l_gain + dt * (-gamma_l * error * nu_c - self.beta * (l_gain - l0))
        command = -k_gain * nu + l_gain * nu_c  # eq. 43
        return command, k_gain, l_gain, decay * model + input_gain * nu_c

    def act_one(self, row: list[float], fresh: bool) -> tuple[float, float]:
        mem = self.memory
        v = self.at["velocity"]
        nu = row[v:v + 2]
        nu_c = self.kinematic.reference_one(row)
        model = nu if fresh else mem["model"][0].tolist()
        k_gains, l_gains = mem["k"][0].tolist(), mem["l"][0].tolist()
        out = [self._law(self._channels[c], k_gains[c], l_gains[c], model[c], nu[c], nu_c[c])
               for c in range(2)]
        mem["k"][0] = [out[0][1], out[1][1]]
        mem["l"][0] = [out[0][2], out[1][2]]
        mem["model"][0] = [out[0][3], out[1][3]]
        return out[0][0], out[1][0]
