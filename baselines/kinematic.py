"""The trajectory tracking (kinematic) controller of eq. 8 (Martins et al. 2008, the
paper's sec. III-A)::

    nu_ref^c = [u_ref^c, omega_ref^c] = A^{-1}(psi) (hd_dot + L tanh(L^{-1} K h_tilde))

with ``A^{-1}(psi) = [[cos psi, sin psi], [-sin psi / a, cos psi / a]]`` (eq. 7),
``h_tilde = h_d - h`` (obs ``position_error_world``, or ``position_error_body``), ``K = diag(k_x, k_y)`` and
``L = diag(l_x, l_y)``. Used alone it assumes ``u = u_ref^c, omega = omega_ref^c``
(eq. 4); the dynamic controller and the MRAC take its output as their reference.

The frame (a deviation on the -v1 ids): the saturation ``L tanh(L^{-1} K h_tilde)`` acts
on each axis of the frame ``h_tilde`` and ``hd_dot`` are given in, so eq. 8 is not
invariant to rotations (on the default row-crop field turned to -2.04 rad, -v0 treats
far fewer weeds than at 0 rad: ``tests/test_invariance.py``). On -v0 that frame is the
world's, as in the paper. The -v1 observation gives no world frame (it is invariant to
the world's orientation by design), so there the controller reads the frame-neutral
fields (:meth:`rowbot_env.ObservationLayout.frame_fields`) and is evaluated in the body
frame at each instant (psi = 0, ``h_tilde`` = forward and lateral error): the same
formula, saturating the forward and lateral errors instead of x and y, which makes it
invariant to the field's orientation. With the errors inside the linear part of tanh
the two coincide.
"""

from __future__ import annotations

from typing import Literal, overload

import numpy as np

from .base import BaselineController, ControllerContext, Fields, Num, positive_gain


class KinematicController(BaselineController):
    """Eq. 8 as a policy.

    Arguments:
        context: the environment's declared configuration (needs ``a > 0``: A of eq. 6
            is singular at ``a = 0``).
        k_x, k_y: gains [1/s] on the position error, > 0.
        l_x, l_y: saturation constants [m/s] of the correction, > 0.
    """

    name = "kinematic"

    def __init__(
        self,
        context: ControllerContext,
        *,
        # Defaults of the kinematic controller used alone, from scripts/tune_baselines.py
        # (dynamics "slow", figure eight, episode RMS error 0.1458 m, 0.1394 m on lap 2;
        # no failure from the starts of the default study on slow or fast).
        # The dynamic controllers and the MRAC tune their own (their ``part_defaults``).
        k_x: float = 0.5,  # scripts/tune_baselines.py: 0.1458 m (k_x = k_y on the grid)
        k_y: float = 0.5,  # scripts/tune_baselines.py: 0.1458 m
        l_x: float = 0.05,  # scripts/tune_baselines.py: 0.1458 m (l_x = l_y on the grid)
        l_y: float = 0.05,  # scripts/tune_baselines.py: 0.1458 m
    ) -> None:
        super().__init__(context)
        if context.a <= 0.0:
            raise ValueError(f"the kinematic controller (eq. 8) needs a > 0 (A of eq. 6 is "
                             f"singular at a = 0), got a={context.a!r}")
        self.k = np.array([positive_gain("k_x", k_x), positive_gain("k_y", k_y)])
        self.l = np.array([positive_gain("l_x", l_x), positive_gain("l_y", l_y)])
        self._k: tuple[float, float] = (float(self.k[0]), float(self.k[1]))
        self._l: tuple[float, float] = (float(self.l[0]), float(self.l[1]))
        k_over_l = self.k / self.l
        self._k_over_l: tuple[float, float] = (float(k_over_l[0]), float(k_over_l[1]))

    # The formulas, once, on components: each argument a Python float (one env,
    # :meth:`reference_one`) or a column of the batch (:meth:`reference`); the same
    # operations in the same order give the same numbers in both.
    def _eq8(self, cos: Num, sin: Num, hd_x: Num, hd_y: Num, tanh_x: Num, tanh_y: Num
             ) -> tuple[Num, Num, Num, Num]:
        """``(u_c, omega_c, v_x, v_y)``: eq. 8 and ``v = hd_dot + L tanh(L^{-1} K h_tilde)``."""
        l_x, l_y = self._l
        v_x = hd_x + l_x * tanh_x
        v_y = hd_y + l_y * tanh_y
        return cos * v_x + sin * v_y, (-sin * v_x + cos * v_y) / self.context.a, v_x, v_y

    def _eq8_rate(self, cos: Num, sin: Num, hd_x: Num, hd_y: Num, tanh_x: Num, tanh_y: Num,
                  hdd_x: Num, hdd_y: Num, u: Num, omega: Num, u_c: Num, omega_c: Num
                  ) -> tuple[Num, Num]:
        """``d(nu_ref^c)/dt`` (see :meth:`reference`)."""
        a = self.context.a
        k_x, k_y = self._k
        h_dot_x = u * cos - a * omega * sin
        h_dot_y = u * sin + a * omega * cos
        v_dot_x = hdd_x + k_x * (1.0 - tanh_x * tanh_x) * (hd_x - h_dot_x)
        v_dot_y = hdd_y + k_y * (1.0 - tanh_y * tanh_y) * (hd_y - h_dot_y)
        u_c_dot = a * omega * omega_c + cos * v_dot_x + sin * v_dot_y
        omega_c_dot = (-omega * u_c - sin * v_dot_x + cos * v_dot_y) / a
        return u_c_dot, omega_c_dot

    @overload
    def reference(self, fields: Fields, derivative: Literal[False] = False) -> np.ndarray: ...

    @overload
    def reference(self, fields: Fields,
                  derivative: Literal[True]) -> tuple[np.ndarray, np.ndarray]: ...

    def reference(self, fields: Fields,
                  derivative: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """``nu_ref^c`` of eq. 8, shape ``(n_envs, 2)``; with ``derivative`` also its time
        derivative ``d(nu_ref^c)/dt`` (eq. 13), computed analytically.

        With ``v = hd_dot + L tanh(L^{-1} K h_tilde)`` and ``nu_ref^c = A^{-1}(psi) v``::

            d(nu_ref^c)/dt = d(A^{-1})/dt v + A^{-1} v_dot
            v_dot          = hd_ddot + K sech^2(L^{-1} K h_tilde) h_tilde_dot
            h_tilde_dot    = hd_dot - A(psi) [u, omega]          (eq. 6)
            d(A^{-1})/dt   = omega [[-sin, cos], [-cos / a, -sin / a]]   (psi_dot = omega)

        so ``u_c_dot = a omega omega_c + cos v_x_dot + sin v_y_dot`` and
        ``omega_c_dot = (-omega u_c - sin v_x_dot + cos v_y_dot) / a``. Every term is in
        the observation (``reference_acceleration_world`` is hd_ddot, ``velocity`` the
        measured u, omega), so no numerical differentiation of nu_ref^c is needed: no
        differentiation noise, no filter lag, and nothing to reset between episodes.
        """
        fields = self.context.layout.frame_fields(dict(fields))  # also from split() alone
        cos, sin = fields["heading"].T
        hd_x, hd_y = fields["reference_velocity"].T
        tanh_x, tanh_y = np.tanh(self.k / self.l * fields["position_error"]).T
        u_c, omega_c, _, _ = self._eq8(cos, sin, hd_x, hd_y, tanh_x, tanh_y)
        nu_c = np.stack([u_c, omega_c], axis=-1)
        if not derivative:
            return nu_c
        u, omega = fields["velocity"].T
        hdd_x, hdd_y = fields["reference_acceleration"].T
        rate = self._eq8_rate(cos, sin, hd_x, hd_y, tanh_x, tanh_y, hdd_x, hdd_y, u, omega,
                              u_c, omega_c)
        return nu_c, np.stack(rate, axis=-1)

    def reference_one(self, row: list[float], derivative: bool = False
                      ) -> tuple[float, ...]:
        """:meth:`reference` for one env's observation ``row`` (Python floats, indexed
        by :attr:`at`): ``(u_c, omega_c)``, with ``derivative``
        ``(u_c, omega_c, u_c_dot, omega_c_dot)``; the same numbers bit for bit."""
        at = self.at
        j, m = at["reference_velocity"], at["position_error"]
        cos, sin = self.heading_one(row)
        hd_x, hd_y = row[j], row[j + 1]
        k_over_l_x, k_over_l_y = self._k_over_l
        # np.tanh, not math.tanh: NumPy's SIMD tanh rounds differently from libm's
        tanh_x = float(np.tanh(k_over_l_x * row[m]))
        tanh_y = float(np.tanh(k_over_l_y * row[m + 1]))
        u_c, omega_c, _, _ = self._eq8(cos, sin, hd_x, hd_y, tanh_x, tanh_y)
        if not derivative:
            return u_c, omega_c
        v, h = at["velocity"], at["reference_acceleration"]
        rate = self._eq8_rate(cos, sin, hd_x, hd_y, tanh_x, tanh_y, row[h], row[h + 1],
                              row[v], row[v + 1], u_c, omega_c)
        return u_c, omega_c, *rate

    def act(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        return self.reference(fields)

    def act_one(self, row: list[float], fresh: bool) -> tuple[float, float]:
        u_c, omega_c = self.reference_one(row)
        return u_c, omega_c
