"""The row-crop task's state for N robots: weeds, the nozzle array, crop damage, and the
field's realities (the tank emptying, wheel slip and caster forces, RTK-GNSS noise, a
lateral slope). Core-level: it imports no environment; the single and the vector
row-crop environments (``rowbot_env.tasks.row_crop.row_crop_env``) drive it around the one simulation
core (:class:`rowbot_env.simulation.core.TrackingCore`).

Every random number comes from the robot's own generator (seeded by ``reset(seed=...)``):
at reset the weeds, then per step the disturbance and the measurement noise.

**The tank (eq. 2).** The robot's mass falls from ``mass_full_kg`` by ``tank_kg`` over
the route (herbicide and fuel, the paper's sec. I). Theta follows eq. 2
(:func:`rowbot_env.theta_from_physical`) through :data:`PHYSICAL_FULL_TANK`, a
physical parameter set chosen so that eq. 2 gives the paper's simulated theta = [1.0,
0.4, 0.2, 1.1, 0.2, ...] at full tank:

* geometry: wheel radius r = R_t = 0.2 m, track d = 1.0 m (the paper's robot is about
  1.1 m x 1.0 m, sec. IV), centre of mass b = 0.25 m ahead of the axle, mass 150 kg full,
  I_z = m (1.1^2 + 1.0^2) / 12 (a uniform box), scaling with the mass;
* motors: R_a / k_a = 1, I_e = 0;
* then theta3 = 0.2 fixes k_PT = 18.75, theta5 = 0.2 fixes k_PR = 37.5, theta1 = 1.0
  fixes k_DT = 3.75, theta2 = 0.4 fixes k_DR, theta4 = 1.1 fixes k_a k_b / R_a + B_e =
  0.375 (k_b = 0.3, B_e = 0.075).

Eq. 2 then gives theta6 = 1.025, not the paper's 0.9: theta6 = 1 + (a positive term)
for positive physical constants, so the paper's simulated 0.9 is not reachable by eq.
2. The task therefore scales each robot's episode theta (the paper's, or a randomised
one) by ``theta_eq2(m) / theta_eq2(m_full)``: at full tank the robot is exactly the
configured plant, and theta1, theta2, theta3, theta5 fall with the mass as eq. 2 says
(theta4, theta6 do not depend on the mass). With the defaults (30 kg of 150 kg used),
theta1 falls from 1.0 to 0.84 and theta3, theta5 by 20 %.

**Slip and caster forces (eq. 1, eq. 3).** delta_u, delta_omega follow a slow random
drift (Ornstein-Uhlenbeck, standard deviation ``drift_u_std``, ``drift_omega_std``,
time constant ``drift_time_s``) plus occasional bumps (Poisson, rate ``bump_rate_hz``,
each a one-period pulse of standard deviation ``bump_u_std``, ``bump_omega_std``);
delta_x, delta_y are a lateral slip velocity of the same drift kind (``slip_std``) in the
body frame, turned into the world frame, plus the downhill slip of a lateral slope
(``slope_rad``, off by default: a slip of ``slope_slip_m_s_per_rad`` m/s per radian
along the field's lateral axis, downhill to the right of the rows' direction, -normal).
These add to the episode's own delta (the tracking keywords ``disturbance`` and
``disturbance_range``, zero by default).

**RTK-GNSS.** The observation's position (h) carries a Gauss-Markov error of standard
deviation ``gnss_position_std`` per axis (about 1 cm: u-blox ZED-F9P, 0.01 m + 1 ppm
CEP) and correlation time ``gnss_time_s``; the heading one of ``gnss_heading_std``. The
true state in ``info`` never carries noise.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rowbot_env.tasks.row_crop.field import CropField
from rowbot_env.simulation.model import theta_from_physical
from rowbot_env.tasks.row_crop.route import RowRoute
from rowbot_env.tasks.row_crop.spray import CropDamage, NozzleArray
from rowbot_env.validation import positive_float

MASS_FULL_KG = 150.0
"""[kg] the robot with a full tank (project choice for a ~1.1 m x 1.0 m field robot)."""


def box_inertia(mass_kg: float) -> float:
    """I_z [kg m^2] of a uniform 1.1 m x 1.0 m box (the paper's robot, sec. IV)."""
    return mass_kg * (1.1**2 + 1.0**2) / 12.0


PHYSICAL_FULL_TANK: dict[str, float] = {
    "R_a": 1.0, "k_a": 1.0, "k_b": 0.3, "r": 0.2, "R_t": 0.2, "I_e": 0.0, "B_e": 0.075,
    "m": MASS_FULL_KG, "I_z": box_inertia(MASS_FULL_KG), "b": 0.25, "d": 1.0,
    "k_PT": 18.75, "k_DT": 3.75, "k_PR": 37.5,
    # theta2 = 0.4: k_DR = k_PR (0.4 - 2 R_t r (I_z + m b^2) / (2 r d k_PR)) (R_a / k_a = 1)
    "k_DR": 37.5 * (0.4 - 0.2 * (box_inertia(MASS_FULL_KG) + MASS_FULL_KG * 0.25**2) / 37.5),
}
"""Physical parameters of eq. 2 (SI units) that give theta1..theta5 of the paper's
simulated robot at full tank (see the module docstring)."""


def theta_at_mass(mass_kg: Any) -> np.ndarray:
    """Theta of eq. 2 (:func:`rowbot_env.theta_from_physical`) for the robot of
    :data:`PHYSICAL_FULL_TANK` at ``mass_kg`` (I_z scaled with the mass): ``(..., 6)``."""
    mass = np.asarray(mass_kg, dtype=np.float64)
    out = np.empty((*mass.shape, 6))
    for index, m in np.ndenumerate(mass):
        params = {**PHYSICAL_FULL_TANK, "m": float(m), "I_z": box_inertia(float(m))}
        out[index] = theta_from_physical(**params)
    return out


def theta_scale(mass_kg: np.ndarray, mass_full_kg: float) -> np.ndarray:
    """``theta_eq2(m) / theta_eq2(m_full)`` per component ``(n, 6)``: eq. 2 is affine in
    the mass for theta1, theta2 and proportional for theta3, theta5, so two evaluations
    give it for every mass (:func:`_scale_line`, computed once per full mass)."""
    intercept, slope = _scale_line(float(mass_full_kg))
    return intercept + slope * np.asarray(mass_kg)[:, None]


@functools.lru_cache(maxsize=8)
def _scale_line(mass_full_kg: float) -> tuple[np.ndarray, np.ndarray]:
    """``(intercept, slope)`` of ``theta_eq2(m) / theta_eq2(m_full)`` in the mass."""
    full, empty = theta_at_mass([mass_full_kg, 0.0])
    return empty / full, (full - empty) / mass_full_kg / full


def rowcrop_config() -> dict[str, Any]:
    """The row-crop task's own keywords (beside the tracking keywords) and defaults."""
    return {
        # --- field and route ---
        "field": None,  # None (4 rows x 10 m, 0.75 m apart, 2 m headland), a CropField,
        # or a dict of CropField.regular keywords (n_rows, length, spacing, headland)
        "field_seed": None,  # int: the field drawn by CropField.generate from this seed
        "working_speed": 0.5,  # [m/s] along the rows
        "turn": "auto",  # headland turns: "auto" (U-turn, Omega if tighter), "u", "omega"
        # --- weeds and spraying ---
        "weed_density": 50.0,  # [weeds/m^2] in the weed band (published 30-100 /m^2)
        "weed_band_width": 0.10,  # [m] band around each row line where weeds grow
        "nozzle_width": 0.15,  # [m] nozzle array width across the robot at h
        "track_width": 1.0,  # [m] between the drive wheels (the paper's robot, d)
        "crop_half_width": 0.05,  # [m] crop strip a wheel must not touch
        "field_margin": 1.0,  # [m] beyond the field's edges the episode terminates
        # --- realities ---
        "mass_full_kg": MASS_FULL_KG,  # [kg]
        "tank_kg": 30.0,  # [kg] used over the route (0: no tank drift)
        "drift_u_std": 0.02,  # [m/s^2] slow drift of delta_u (caster drag)
        "drift_omega_std": 0.05,  # [rad/s^2] slow drift of delta_omega
        "drift_time_s": 5.0,  # [s] correlation time of the drifts
        "slip_std": 0.005,  # [m/s] lateral wheel slip (body frame)
        "bump_rate_hz": 0.2,  # [1/s] bumps (clods, ruts)
        "bump_u_std": 0.3,  # [m/s^2] bump pulse on delta_u, one period
        "bump_omega_std": 1.0,  # [rad/s^2] bump pulse on delta_omega
        "slope_rad": 0.0,  # [rad] lateral slope, falling to the right of the rows (0: flat)
        "slope_slip_m_s_per_rad": 0.2,  # [m/s per rad] downhill slip on a slope
        "gnss_position_std": 0.01,  # [m] RTK-GNSS position error per axis
        "gnss_heading_std": 0.005,  # [rad] heading error
        "gnss_time_s": 2.0,  # [s] correlation time of the GNSS errors
        # --- reward ---
        "reward_weed_weight": 1.0,  # per treated weed
        "reward_damage_weight": 5.0,  # per wheel entering a crop row
    }


REALITY_KEYS = ("tank_kg", "drift_u_std", "drift_omega_std", "slip_std", "bump_rate_hz",
                "gnss_position_std", "gnss_heading_std", "slope_rad")
"""Keywords that switch a reality off when set to 0 (the clean task)."""


RANGES = {
    "weed_density": (0.0, 1000.0),  # [weeds/m^2]: every weed of the field is held
    "slope_rad": (0.0, 0.35),  # [rad] about 20 deg, past which a field robot slides
    "track_width": (0.1, 5.0),  # [m]
    "mass_full_kg": (1.0, 10_000.0),  # [kg]
    "gnss_position_std": (0.0, 10.0),  # [m] (an uncorrected GNSS is about 3 m)
    "gnss_heading_std": (0.0, 1.0),  # [rad]
    "slip_std": (0.0, 1.0),  # [m/s] lateral slip: at 1 m/s the robot slides as it drives
}
"""Accepted ranges of row-crop keywords whose larger values are not a field robot."""
MIN_WORKING_SPEED = 0.01
"""[m/s] slowest working speed (issue 19: 5e-324 m/s gave an infinite route, 1e-300 m/s
took minutes; 0.05 m/s, the slowest real one, works)."""
MIN_TANK_KG = 1e-3
"""[kg] smallest tank but none (``tank_kg = 0``): issue 19, a tank of 1e-300 kg ran as if
there were none; a gram already changes the robot's mass by less than 1e-5."""


@dataclass(frozen=True)
class RowCropSpec:
    """The checked row-crop keywords, the field and the route."""

    field: CropField
    route: RowRoute
    values: dict[str, Any]

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["values"][name]
        except KeyError:
            raise AttributeError(name) from None


def build_spec(cfg: dict[str, Any], limits: Any) -> RowCropSpec:
    """Check the row-crop keywords of ``cfg`` and build the field and the route
    (``limits``: :class:`rowbot_env.tasks.row_crop.route.DriveLimits`). ``ValueError`` naming the
    keyword for a bad value."""
    values: dict[str, Any] = {}
    defaults = rowcrop_config()
    for key in defaults:
        if key in ("field", "field_seed", "turn"):
            continue
        values[key] = positive_float(key, cfg[key], allow_zero=key in REALITY_KEYS or key in (
            "reward_weed_weight", "reward_damage_weight", "bump_u_std", "bump_omega_std",
            "weed_density"))
    for key, (low, high) in RANGES.items():  # issue 19: physically meaningful values only
        if not low <= values[key] <= high:
            raise ValueError(f"{key} must be from {low:g} to {high:g}, got {values[key]!r}")
    if values["working_speed"] < MIN_WORKING_SPEED:
        raise ValueError(f"working_speed must be at least {MIN_WORKING_SPEED:g} m/s, got "
                         f"{values['working_speed']!r}")
    if 0.0 < values["tank_kg"] < MIN_TANK_KG:
        raise ValueError(f"tank_kg must be 0 (no tank) or from {MIN_TANK_KG:g} kg to below "
                         f"mass_full_kg, got {values['tank_kg']!r}")
    if values["tank_kg"] >= values["mass_full_kg"]:
        raise ValueError(f"tank_kg must be below mass_full_kg = {values['mass_full_kg']} kg, "
                         f"got {values['tank_kg']!r}")
    field = cfg["field"]
    seed = cfg["field_seed"]
    if seed is not None:
        if field is not None and not isinstance(field, dict):
            raise ValueError("pass field_seed with field=None or a dict of generate keywords, "
                             f"got field={field!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"field_seed must be None or an integer >= 0, got {seed!r}")
        field = CropField.generate(np.random.default_rng(int(seed)), **(field or {}))
    elif field is None:
        field = CropField.regular()
    elif isinstance(field, dict):
        try:
            field = CropField.regular(**field)
        except TypeError as why:
            raise ValueError(f"field keywords are invalid: {why}") from None
    elif not isinstance(field, CropField):
        raise ValueError(f"field must be None, a CropField or a dict of CropField.regular "
                         f"keywords, got {field!r}")
    route = RowRoute(field, working_speed=values["working_speed"], limits=limits,
                     turn=cfg["turn"])
    if values["nozzle_width"] >= field.min_spacing:
        raise ValueError(f"nozzle_width (the nozzle array, {values['nozzle_width']!r} m) must "
                         f"be below the row spacing {field.min_spacing:.4g} m")
    if values["weed_band_width"] >= field.min_spacing:
        raise ValueError(f"weed_band_width must be below the row spacing "
                         f"{field.min_spacing:.4g} m, got {values['weed_band_width']!r}")
    if 2.0 * values["crop_half_width"] >= field.min_spacing:
        raise ValueError(f"crop_half_width must be below half the row spacing "
                         f"{field.min_spacing / 2:.4g} m, got {values['crop_half_width']!r}")
    return RowCropSpec(field, route, {**values, "field_seed": seed, "turn": cfg["turn"]})


INFO_KEYS = ("weeds_total", "weeds_passed", "weeds_treated", "weeds_missed",
             "crop_damage", "row", "lateral_error", "spraying", "mass_kg")


class StepNoise:
    """The per-step random numbers of N robots (:data:`rowbot_env.tasks.row_crop.row_crop_kernels.NOISE_WIDTH`
    a step: drift, slip, bump, GNSS), drawn from each robot's own generator in blocks of
    ``block_steps`` steps, for every robot that needs a block in one compiled call
    (:func:`rowbot_env.tasks.row_crop.row_crop_kernels.fill_noise`) instead of three NumPy calls per robot
    and step.

    A block holds exactly the numbers a step-by-step draw would take, in its order. When
    an episode ends before its block is used up, :meth:`release` rewinds the generator to
    where the step-by-step draw would have left it (the state saved before the block,
    then the used steps drawn again), so the next episode's start, plant and weeds are
    the same numbers as without blocks. A generator replaced meanwhile
    (``reset(seed=...)``) is simply dropped.

    The compiled call reads the generators from a ``numba.typed.List`` (putting a
    generator into it costs about 0.1 ms, once per seeding); it is rebuilt after
    unpickling."""

    def __init__(self, num_robots: int, block_steps: int = 64) -> None:
        from rowbot_env.tasks.row_crop.row_crop_kernels import NOISE_WIDTH

        self.block_steps = int(block_steps)
        self.values = np.zeros((num_robots, self.block_steps, NOISE_WIDTH))
        self.used = np.full(num_robots, self.block_steps, dtype=np.int64)
        self.owners: list[np.random.Generator | None] = [None] * num_robots
        self._saved: list[Any] = [None] * num_robots
        self._natives: Any = None  # numba.typed.List of the generators, by robot
        self._native_owners: list[np.random.Generator | None] = [None] * num_robots

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_natives"] = None  # native handles do not pickle; rebuilt on first use
        state["_native_owners"] = [None] * len(self.owners)
        return state

    def _native(self, index: np.ndarray, rngs: Sequence[np.random.Generator | None]) -> Any:
        """The typed list holding the generators of robots ``index`` at their slots."""
        if self._natives is None:
            from numba.typed import List

            self._natives = List()
            placeholder = np.random.default_rng(0)  # for robots without one yet
            for rng in rngs:
                self._natives.append(placeholder if rng is None else rng)
            self._natives[0] = self._natives[0]  # compiles the item assignment here, once
            self._native_owners = list(rngs)
        for i in index:
            if self._native_owners[i] is not rngs[i]:
                self._natives[i] = rngs[i]
                self._native_owners[i] = rngs[i]
        return self._natives

    def take(self, index: np.ndarray, rngs: Sequence[np.random.Generator | None]) -> np.ndarray:
        """One step's numbers ``(len(index), NOISE_WIDTH)`` of robots ``index`` (``rngs``:
        every robot's generator, by robot)."""
        from rowbot_env.tasks.row_crop.row_crop_kernels import fill_noise

        used = self.used[index]
        refill = index[used >= self.block_steps]
        if len(refill):
            for i in refill:
                rng = rngs[i]
                assert rng is not None, "a robot draws noise before its first reset"
                self._saved[i] = rng.bit_generator.state
                self.owners[i] = rng
            fill_noise(self._native(refill, rngs), refill,
                       np.full(len(refill), self.block_steps, dtype=np.int64), self.values)
            used[used >= self.block_steps] = 0
        rows = self.values.reshape(-1, self.values.shape[2])[index * self.block_steps + used]
        self.used[index] = used + 1
        return rows

    def release(self, index: np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Robots ``index`` end their episode before their next draw from ``rngs`` (the
        generators of those robots, in order): each generator is put where a
        step-by-step draw would have left it."""
        from rowbot_env.tasks.row_crop.row_crop_kernels import fill_noise

        rewind = [j for j, (i, rng) in enumerate(zip(index, rngs))
                  if self.used[i] < self.block_steps and self.owners[i] is rng]
        if rewind:
            robots = np.asarray(index, dtype=np.intp)[rewind]
            for i in robots:
                self.owners[i].bit_generator.state = self._saved[i]
            scratch = np.empty((len(self.used), 1, self.values.shape[2]))
            fill_noise(self._native(robots, self.owners), robots, self.used[robots], scratch)
        for i in index:
            self.used[i] = self.block_steps
            self.owners[i] = None
            self._saved[i] = None


class RowCropState:
    """The task's state of N robots; see the module docstring. The per-step work runs
    compiled (:mod:`rowbot_env.tasks.row_crop.row_crop_kernels`), for all robots in a few calls.

    Arguments:
        spec: the checked keywords, field and route.
        num_robots: N.
        dt: control period [s].
        a: wheel axle to h [m].
    """

    def __init__(self, spec: RowCropSpec, num_robots: int, dt: float, a: float) -> None:
        self.spec, self.n, self.dt = spec, int(num_robots), float(dt)
        n = self.n
        field = spec.field
        self.nozzles = NozzleArray([_no_weeds()] * n, spec.nozzle_width, field)
        mean = spec.weed_density * field.length * spec.weed_band_width * field.n_rows
        self.nozzles.reserve(int(mean + 6.0 * math.sqrt(mean) + 8))  # rarely widened
        self.damage = CropDamage(field, n, spec.track_width, a, spec.crop_half_width)
        self.damage.reset_rows(np.arange(n), np.zeros((n, 2)), np.zeros(n))
        self.noise = StepNoise(n)
        self.base_theta = np.tile([1.0, 0.4, 0.2, 1.1, 0.2, 0.9], (n, 1))
        self.base_delta = np.zeros((n, 5))  # the episode's own delta (configured or drawn)
        self.drift = np.zeros((n, 3))  # OU states: delta_u, delta_omega, lateral slip
        self.gnss = np.zeros((n, 3))  # Gauss-Markov errors: x, y [m], psi [rad]
        self.prev_pose = np.zeros((n, 3))  # h, psi at the last step
        self.info = {k: np.zeros(n) for k in INFO_KEYS}
        self.info["is_success"] = np.zeros(n, dtype=bool)  # set by the environment's step
        self.duration_s = spec.route.duration_s
        self._noise_rows = np.zeros((0, 8))  # this step's, for the GNSS after the step
        self._noise_index = np.zeros(0, dtype=np.intp)
        # the compiled kernels' constant inputs
        self._geo = self.nozzles.geometry
        self._offsets = np.asarray(field.offsets, dtype=np.float64)
        off = self._offsets
        half = field.min_spacing / 2.0 if field.n_rows > 1 else field.headland
        self._edges = np.concatenate([[off[0] - half], (off[:-1] + off[1:]) / 2.0,
                                      [off[-1] + half]])
        decay = math.exp(-dt / spec.drift_time_s)
        down = (-field.normal * spec.slope_slip_m_s_per_rad * spec.slope_rad
                if spec.slope_rad else np.zeros(2))
        self._plant_params = np.array([
            dt, self.duration_s, spec.mass_full_kg, spec.tank_kg, decay,
            math.sqrt(1.0 - decay * decay), spec.drift_u_std, spec.drift_omega_std,
            spec.slip_std, 1.0 - math.exp(-spec.bump_rate_hz * dt), spec.bump_u_std,
            spec.bump_omega_std, 1.0 if spec.slope_rad else 0.0, down[0], down[1]])
        self._scale = _scale_line(float(spec.mass_full_kg))
        decay = math.exp(-dt / spec.gnss_time_s)
        self._gnss = (decay, math.sqrt(1.0 - decay * decay),
                      np.array([spec.gnss_position_std, spec.gnss_position_std,
                                spec.gnss_heading_std]))
        self._mass_params = np.array([spec.mass_full_kg, spec.tank_kg, self.duration_s])
        self._step_treated = np.zeros(n, dtype=np.int64)
        self._step_damage = np.zeros(n, dtype=np.int64)
        self._outside = np.zeros(n, dtype=np.bool_)
        self._info_rows = np.zeros((4, n))

    # ------------------------------------------------------------------ episodes
    def release(self, index: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Robots ``index`` are about to start an episode with draws from ``rngs``
        (:meth:`StepNoise.release`)."""
        self.noise.release(np.asarray(index, dtype=np.intp), rngs)

    def reset(self, index: np.ndarray, rngs: list[np.random.Generator], state: np.ndarray,
              theta: np.ndarray, delta: np.ndarray) -> None:
        """Start robots ``index`` (true states ``(k, 5)``, the episode's theta ``(k, 6)``
        and delta ``(k, 5)``): new weeds from their generators, nothing treated or
        damaged, realities at rest."""
        spec, field = self.spec, self.spec.field
        index = np.asarray(index, dtype=np.intp)
        # per robot, from its generator in this order: the weeds as scatter_weeds draws
        # them (a Poisson count per row, along, lateral), then the stationary GNSS error
        mean = spec.weed_density * field.length * spec.weed_band_width
        half_band = spec.weed_band_width / 2.0
        counts = np.empty((len(index), field.n_rows), dtype=np.int64)
        along, lateral = [], []
        gnss = np.empty((len(index), 3))
        for j, rng in enumerate(rngs):
            counts[j] = rng.poisson(mean, field.n_rows)
            m = int(counts[j].sum())
            along.append(rng.uniform(0.0, field.length, m))
            lateral.append(rng.uniform(-half_band, half_band, m))
            rng.standard_normal(out=gnss[j])
        self.nozzles.set_drawn_weeds(index, counts, np.concatenate([np.zeros(0), *along]),
                                     np.concatenate([np.zeros(0), *lateral]))
        self.gnss[index] = gnss * self._gnss[2]
        self.base_theta[index] = theta
        self.base_delta[index] = delta
        self.drift[index] = 0.0
        self.prev_pose[index] = state[:, :3]
        self.damage.reset_rows(index, state[:, :2], state[:, 2])

    # --------------------------------------------------------------------- steps
    def take_noise(self, index: np.ndarray,
                   rngs: Sequence[np.random.Generator | None]) -> np.ndarray:
        """This step's random numbers of robots ``index`` (from their generators,
        ``rngs`` by robot) as an ``(N, NOISE_WIDTH)`` array by robot (zeros for the
        others); kept for :meth:`measure`."""
        rows = self.noise.take(index, rngs)
        self._noise_rows, self._noise_index = rows, index
        noise = np.zeros((self.n, rows.shape[1]))
        noise[index] = rows
        return noise

    @property
    def plant_parameters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(params, theta scale intercept, theta scale slope)`` of the compiled step:
        dt, route duration, full mass, tank, drift decay and spread, the drift standard
        deviations, bump probability and sizes, slope flag and downhill slip (x, y); the
        tank's eq. 2 scaling of theta is ``intercept + slope * mass``."""
        return self._plant_params, self._scale[0], self._scale[1]

    def account(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Treated weeds and crop-damage events of the step just made (true states
        ``(5, N)`` after the step): ``(treated (N,), damage (N,))``. The nozzles spray
        while the robot is in a row (its h in the row's strip), off in the headland: the
        row sprayed over the step is the one h is in at the step's start, else at its end
        (neither row end is lost to a step straddling it)."""
        from rowbot_env.tasks.row_crop.row_crop_kernels import account

        nozzles, damage, spec = self.nozzles, self.damage, self.spec
        assert damage._prev is not None and damage._inside is not None
        counts = np.zeros((self.n, 3), dtype=np.int64)
        counts[:, :2] = nozzles.tally[:, :2]
        counts[:, 2] = damage.events
        account(state, self.prev_pose, self._geo, self._offsets, self._edges,
                spec.field.length, nozzles.xy, nozzles.along, nozzles.row_start,
                nozzles.max_lateral, nozzles.passed, nozzles.treated, nozzles.width / 2.0,
                damage.a, damage.track_width / 2.0, damage.row_half_width, damage._prev,
                damage._inside, counts, self._step_treated, self._step_damage,
                spec.field.headland, spec.field_margin, self._outside)
        nozzles.tally[:, :2] = counts[:, :2]
        damage.events[:] = counts[:, 2]
        return self._step_treated.copy(), self._step_damage.copy()

    def measure(self, stepped: np.ndarray) -> np.ndarray:
        """Advance the GNSS errors one period for the robots that stepped (a boolean
        ``(N,)``; the others were just reset), with the numbers drawn for this step by
        :meth:`take_noise`, and return them ``(N, 3)``."""
        from rowbot_env.tasks.row_crop.row_crop_kernels import advance_gnss

        keep = stepped[self._noise_index]
        advance_gnss(self.gnss, self._noise_rows[keep], self._noise_index[keep],
                     *self._gnss)
        return self.gnss

    def observe(self, state: np.ndarray, command: np.ndarray, diverged: np.ndarray,
                table: np.ndarray, steps: np.ndarray, safe: float, size: int,
                index: np.ndarray | None = None) -> np.ndarray | None:
        """The observation ``(N, size)`` from every robot's measured pose (true state
        ``(5, N)`` plus the GNSS error), the reference rows ``table[steps]``, and the
        task's numbers of ``info`` (of the true state, never the noisy measurement). With
        ``index``, only those robots' info is updated (no observation: None)."""
        from rowbot_env.tasks.row_crop.row_crop_kernels import observe

        with_obs = index is None
        obs = np.empty((self.n, size) if with_obs else (0, size), dtype=np.float32)
        rows = self._info_rows
        observe(np.arange(self.n) if index is None else np.asarray(index, dtype=np.intp),
                state, command, diverged, self.gnss, table, steps, safe, self._geo,
                self._offsets, self._edges, self.spec.field.length, self.dt,
                self._mass_params, with_obs, obs, rows)
        tally, total, events = self.nozzles.tally, self.nozzles.total, self.damage.events
        info = self.info
        info["weeds_total"] = total.astype(np.float64)
        info["weeds_passed"] = tally[:, 0].astype(np.float64)
        info["weeds_treated"] = tally[:, 1].astype(np.float64)
        info["weeds_missed"] = info["weeds_passed"] - info["weeds_treated"]
        info["crop_damage"] = events.astype(np.float64)
        info["row"] = rows[0].copy()
        info["lateral_error"] = rows[1].copy()
        info["spraying"] = rows[2].copy()
        info["mass_kg"] = rows[3].copy()
        return obs if with_obs else None

    def outside(self) -> np.ndarray:
        """True where h has left the field (beyond ``field_margin`` of its headlands and
        outer rows) after the step :meth:`account` accounted for."""
        return self._outside.copy()


def _no_weeds() -> Any:
    from rowbot_env.tasks.row_crop.spray import Weeds

    return Weeds(np.zeros((0, 2)), np.zeros(0, dtype=int), np.zeros(0), np.zeros(0))
