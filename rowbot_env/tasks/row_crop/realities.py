"""The row-crop task's state for N robots: weeds, the nozzle array, crop damage, and the
field's realities (the tank emptying, wheel slip and caster forces, RTK-GNSS noise, a
lateral slope). Core-level: it imports no environment; the single and the vector
row-crop environments (``rowbot_env.tasks.row_crop.row_crop_env``) drive it around the one simulation
core (:class:`rowbot_env.simulation.core.TrackingCore`).

Every random number comes from the robot's own generator (seeded by ``reset(seed=...)``):
at reset the weeds and the GNSS error (then, only for a ``detection_rate`` strictly
between 0 and 1, one uniform per weed: whether the detector will detect it), then per
step the disturbance and the measurement noise.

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

**A large payload.** ``tank_kg`` may be any fraction of ``mass_full_kg`` below 1 (a
sprayer tank or seed hopper of 120 kg on a 150 kg robot: theta1 falls to 0.36, theta3
and theta5 to a fifth), and ``payload_change="fills"`` gathers it instead (a harvest or
weed bin: the robot starts at ``mass_full_kg - tank_kg`` and ends at ``mass_full_kg``,
where it is the configured plant). The mass changes linearly in the route's time either
way (:func:`payload_line`).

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

**GNSS outages** (off by default). With ``gnss_outage_rate_hz`` > 0 a correction outage
starts at that Poisson rate while none is on and lasts ``gnss_outage_s``; meanwhile the
measured position drifts like dead reckoning (a Gauss-Markov drift velocity of
``gnss_outage_drift_std`` per axis and correlation time ``gnss_outage_drift_time_s``,
integrated), calibrated to the published figures for an RTK correction outage (1-5 cm
after 1-5 min, 5-9 cm after 6-10 min, 10-15 cm after 11-20 min: :data:`OUTAGE_DRIFT_STD`);
the RTK errors above stay on, the heading's is unchanged, and the drift is gone when the
outage ends. Three more numbers per step come from the robot's generator then, after the
others (:func:`rowbot_env.tasks.row_crop.row_crop_kernels.outage_step`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rowbot_env.simulation.core import INFO_ROWS, check_scalar_action, info_dict
from rowbot_env.simulation.dynamics import STEP_ROWS
from rowbot_env.tasks.row_crop.field import CropField
from rowbot_env.simulation.model import theta_from_physical
from rowbot_env.tasks.row_crop.route import RowRoute
from rowbot_env.tasks.row_crop.spray import (
    CropDamage,
    DropOnDemand,
    NozzleArray,
    check_flag,
    check_nozzle_count,
)
from rowbot_env.validation import choice, positive_float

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


def payload_line(mass_full_kg: float, tank_kg: float, payload_change: str
                 ) -> tuple[float, float]:
    """``(mass at the route's start [kg], its drop over the route [kg])``: the mass at
    route fraction f is ``start - drop * f`` (:func:`rowbot_env.tasks.row_crop.row_crop_kernels.step_task`).
    ``"empties"``: from ``mass_full_kg`` down by ``tank_kg``; ``"fills"``: from
    ``mass_full_kg - tank_kg`` up to ``mass_full_kg`` (a negative drop)."""
    if payload_change == "fills":
        return mass_full_kg - tank_kg, -tank_kg
    return mass_full_kg, tank_kg


OUTAGE_DRIFT_STD = 1.5e-4
"""[m/s] per axis: with :data:`OUTAGE_DRIFT_TIME_S` the median horizontal drift is
1.0 cm after 1 min, 4.8 cm after 5, 5.7 after 6, 8.8 after 10, 9.5 after 11 and 15 cm
after 20 min (:func:`outage_drift_median`), against the published figures for an RTK
correction outage: 1-5 cm after 1-5 min, 5-9 cm after 6-10 min, 10-15 cm after 11-20
min (tests/test_levels.py checks the simulated drift against them)."""
OUTAGE_DRIFT_TIME_S = 480.0
"""[s] the drift velocity's correlation time: shorter would bend the growth toward
sqrt(t) (too flat for the published figures), longer toward t (too steep after 10 min)."""


def outage_drift_median(t_s: Any, drift_std: float = OUTAGE_DRIFT_STD,
                        drift_time_s: float = OUTAGE_DRIFT_TIME_S) -> Any:
    """Median horizontal dead-reckoning error [m] ``t_s`` seconds into an outage: each
    axis integrates a stationary Gauss-Markov velocity, variance ``2 s^2 T^2 (x - 1 +
    exp(-x))`` with ``x = t / T``; the horizontal error is Rayleigh, median ``sqrt(2 ln
    2)`` times the per-axis standard deviation."""
    x = np.asarray(t_s, dtype=np.float64) / drift_time_s
    axis = drift_std * drift_time_s * np.sqrt(2.0 * (x - 1.0 + np.exp(-x)))
    return math.sqrt(2.0 * math.log(2.0)) * axis


def rowcrop_config() -> dict[str, Any]:
    """The row-crop task's own keywords (beside the tracking keywords) and defaults."""
    return {
        # --- field and route ---
        "field": None,  # None (4 rows x 10 m, 0.75 m apart, 2 m headland), a CropField,
        # or a dict of CropField.regular keywords (n_rows, length, spacing, headland),
        # or, with amplitude and wavelength, of CropField.sinusoidal's (curved rows)
        "field_seed": None,  # int: the field drawn by CropField.generate from this seed
        "working_speed": 0.5,  # [m/s] along the rows
        # None, or K >= 2 factors of working_speed at equally spaced points along each row
        # (entry to exit), each times working_speed up to the command limit (RowRoute)
        "row_speed_profile": None,
        "turn": "auto",  # headland turns: "auto" (U-turn, Omega if tighter), "u", "omega"
        # --- weeds and spraying ---
        "weed_density": 50.0,  # [weeds/m^2] in the weed band (published 30-100 /m^2)
        "weed_band_width": 0.10,  # [m] band around each row line where weeds grow
        "nozzle_width": 0.15,  # [m] nozzle array width across the robot at h
        # drop-on-demand spraying (spray.DropOnDemand, docs/herbicide.md): info only
        "nozzle_count": 6,  # nozzles across the array (2.5 cm each by default)
        "detector_look_ahead": 0.5,  # [m] detector line ahead of the array
        "detection_rate": 1.0,  # fraction of weeds detected (< 1: one draw per weed)
        "detector_latency_s": 0.1,  # [s] from a weed seen to its detection reported
        "latency_compensation": True,  # schedule from the time seen (False: reported)
        "spray_margin": 0.025,  # [m] nozzle open this far before and after the weed
        "track_width": 1.0,  # [m] between the drive wheels (the paper's robot, d)
        "crop_half_width": 0.05,  # [m] crop strip a wheel must not touch
        # None (-v0): any field; a distance [m] (-v1: 0.05): refuse a field or track on
        # which a wheel would drive within it of a crop strip (check_wheel_rows)
        "wheel_row_clearance": None,
        "field_margin": 1.0,  # [m] beyond the field's edges the episode terminates
        # --- realities ---
        "mass_full_kg": MASS_FULL_KG,  # [kg]
        "tank_kg": 30.0,  # [kg] used over the route (0: no tank drift)
        # "empties" (a sprayer tank, a seed hopper: mass_full_kg -> mass_full_kg - tank_kg)
        # or "fills" (a harvest or weed bin: mass_full_kg - tank_kg -> mass_full_kg)
        "payload_change": "empties",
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
        # GNSS correction outages with dead-reckoning drift (0: none; issue 17 part 2)
        "gnss_outage_rate_hz": 0.0,  # [1/s] outages starting, Poisson, while none is on
        "gnss_outage_s": 300.0,  # [s] each outage's length
        "gnss_outage_drift_std": OUTAGE_DRIFT_STD,  # [m/s] drift velocity per axis
        "gnss_outage_drift_time_s": OUTAGE_DRIFT_TIME_S,  # [s] its correlation time
        # --- reward ---
        "reward_weed_weight": 1.0,  # per treated weed
        "reward_damage_weight": 5.0,  # per wheel entering a crop row
    }


REALITY_KEYS = ("tank_kg", "drift_u_std", "drift_omega_std", "slip_std", "bump_rate_hz",
                "gnss_position_std", "gnss_heading_std", "slope_rad", "gnss_outage_rate_hz",
                "gnss_outage_drift_std")
"""Keywords that switch a reality off when set to 0 (the clean task)."""


RANGES = {
    "weed_density": (0.0, 1000.0),  # [weeds/m^2]: every weed of the field is held
    "slope_rad": (0.0, 0.35),  # [rad] about 20 deg, past which a field robot slides
    "track_width": (0.1, 5.0),  # [m]
    "mass_full_kg": (1.0, 10_000.0),  # [kg]
    "gnss_position_std": (0.0, 10.0),  # [m] (an uncorrected GNSS is about 3 m)
    "gnss_heading_std": (0.0, 1.0),  # [rad]
    "slip_std": (0.0, 1.0),  # [m/s] lateral slip: at 1 m/s the robot slides as it drives
    "gnss_outage_rate_hz": (0.0, 1.0),  # [1/s] past one a second the fix is never back
    "gnss_outage_s": (0.05, 7200.0),  # [s] one period to two hours
    "gnss_outage_drift_std": (0.0, 0.1),  # [m/s] (0.1: 6 m a minute, no receiver's)
    "gnss_outage_drift_time_s": (1.0, 1e5),  # [s]
    "detection_rate": (0.0, 1.0),  # a probability
    "detector_look_ahead": (1e-3, 10.0),  # [m]
    "detector_latency_s": (0.0, 5.0),  # [s]
    "spray_margin": (1e-4, 1.0),  # [m]
}
"""Accepted ranges of row-crop keywords whose larger values are not a field robot."""
MIN_WORKING_SPEED = 0.01
"""[m/s] slowest working speed (issue 19: 5e-324 m/s gave an infinite route, 1e-300 m/s
took minutes; 0.05 m/s, the slowest real one, works)."""
PAYLOAD_CHANGES = ("empties", "fills")
"""Values of ``payload_change``: the payload of ``tank_kg`` is used up over the route
(the robot starts at ``mass_full_kg``) or gathered (it ends at ``mass_full_kg``)."""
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
        if key in ("field", "field_seed", "turn", "wheel_row_clearance", "payload_change",
                   "row_speed_profile", "nozzle_count", "latency_compensation"):
            continue
        values[key] = positive_float(key, cfg[key], allow_zero=key in REALITY_KEYS or key in (
            "reward_weed_weight", "reward_damage_weight", "bump_u_std", "bump_omega_std",
            "weed_density", "detection_rate", "detector_latency_s"))
    values["nozzle_count"] = check_nozzle_count(cfg["nozzle_count"])
    values["latency_compensation"] = check_flag("latency_compensation",
                                                cfg["latency_compensation"])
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
    payload_change = choice("payload_change", cfg["payload_change"], PAYLOAD_CHANGES)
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
            field = CropField.from_keywords(field)
        except TypeError as why:
            raise ValueError(f"field keywords are invalid: {why}") from None
    elif not isinstance(field, CropField):
        raise ValueError(f"field must be None, a CropField or a dict of CropField.regular "
                         f"keywords, got {field!r}")
    route = RowRoute(field, working_speed=values["working_speed"], limits=limits,
                     turn=cfg["turn"], row_speed_profile=cfg["row_speed_profile"])
    if values["nozzle_width"] >= field.min_spacing:
        raise ValueError(f"nozzle_width (the nozzle array, {values['nozzle_width']!r} m) must "
                         f"be below the row spacing {field.min_spacing:.4g} m")
    if values["weed_band_width"] >= field.min_spacing:
        raise ValueError(f"weed_band_width must be below the row spacing "
                         f"{field.min_spacing:.4g} m, got {values['weed_band_width']!r}")
    if 2.0 * values["crop_half_width"] >= field.min_spacing:
        raise ValueError(f"crop_half_width must be below half the row spacing "
                         f"{field.min_spacing / 2:.4g} m, got {values['crop_half_width']!r}")
    clearance = cfg["wheel_row_clearance"]
    if clearance is not None:
        clearance = positive_float("wheel_row_clearance", clearance, allow_zero=True)
        check_wheel_rows(field, values["track_width"], values["crop_half_width"], clearance)
    return RowCropSpec(field, route, {**values, "field_seed": seed, "turn": cfg["turn"],
                                      "wheel_row_clearance": clearance,
                                      "payload_change": payload_change,
                                      "row_speed_profile": cfg["row_speed_profile"]})


def check_wheel_rows(field: CropField, track_width: float, crop_half_width: float,
                     clearance: float) -> None:
    """``ValueError`` if a wheel of a robot driving h along a row's centre line (the
    wheels ``track_width / 2`` either side of it) would be within ``crop_half_width +
    clearance`` of any row line (the row driven or another): then every pass puts that
    wheel on the crop (on the default 1.0 m track with rows 0.5 m apart, each wheel
    sits on the neighbouring row: 6 damage events on 4 rows, for every controller). The
    message names the track, the spacings and the valid tracks for the field."""
    offsets = np.asarray(field.offsets)
    half = 0.5 * track_width
    keep = crop_half_width + clearance
    gaps = np.abs(offsets[:, None] - offsets[None, :])  # 0 on the diagonal: the row driven
    near = np.abs(gaps - half) <= keep
    if not near.any():
        return
    i, j = (int(v) for v in np.argwhere(near)[0])
    distances = np.unique(np.round(gaps[np.triu_indices(len(offsets), 1)], 9))
    bad = [(max(0.0, 2.0 * (d - keep)), 2.0 * (d + keep)) for d in [0.0, *distances]]
    spacing = ", ".join(f"{d:.4g}" for d in np.diff(offsets)[:6])
    what = "on the row it drives" if i == j else f"on row {j} while h follows row {i}"
    raise ValueError(
        f"track_width={track_width!r} m puts a wheel {what} (wheels {half:.4g} m either "
        f"side of h; row spacing {spacing} m; crop_half_width {crop_half_width:g} m plus "
        f"wheel_row_clearance {clearance:g} m): every controller would damage the crop "
        f"on every pass. Valid tracks avoid "
        + ", ".join(f"[{lo:.4g}, {hi:.4g}] m" for lo, hi in bad[:6])
        + "; choose another track_width or row spacing (or wheel_row_clearance=None, as "
        "-v0, to allow it)")


INFO_KEYS = ("weeds_total", "weeds_passed", "weeds_treated", "weeds_missed",
             "crop_damage", "row", "lateral_error", "spraying", "mass_kg",
             "weeds_detected", "weeds_hit", "sprayed_area", "broadcast_area")
"""The task's ``info`` keys, the rows of the compiled step's ``task_info``; the last four
are the drop-on-demand spraying's (:class:`rowbot_env.tasks.row_crop.spray.DropOnDemand`:
weeds detected, weeds hit, sprayed and broadcast area [m^2])."""


class RowCropState:
    """The task's state of N robots; see the module docstring. Its work runs compiled
    (:mod:`rowbot_env.tasks.row_crop.row_crop_kernels`): a step of every robot is one
    call (:meth:`step`; the single environment's step and info, :meth:`step_one`), the
    start of some robots' episodes two (:meth:`reset`). The compiled step's persistent
    arguments (this state's arrays, the core's plant, the constants) go to it as one
    object (:class:`rowbot_env.tasks.row_crop.row_crop_kernels.StepPersistent`), built
    once and again only when the weeds' arrays are widened.

    The random numbers come from the robots' own generators, read by the compiled calls
    from a ``numba.typed.List`` (:meth:`generators`; putting a generator into it costs
    about 0.1 ms, once per seeding; rebuilt after unpickling): per robot, at the start
    of an episode the weeds and the stationary GNSS error, then at every step the
    :data:`rowbot_env.tasks.row_crop.row_crop_kernels.NOISE_WIDTH` numbers of the drift,
    slip, bump and GNSS, drawn when the step runs (so an episode that ends leaves the
    generator where the step-by-step draws leave it).

    Arguments:
        spec: the checked keywords, field and route.
        num_robots: N.
        dt: control period [s].
        a: wheel axle to h [m].
        max_error: tracking error [m] past which an episode terminates.
        obs_size: length of the observation (the tracking layout and the two row-crop
            fields).
    """

    def __init__(self, spec: RowCropSpec, num_robots: int, dt: float, a: float,
                 max_error: float, obs_size: int) -> None:
        from rowbot_env.tasks.row_crop.row_crop_kernels import (
            NOISE_WIDTH,
            OUTAGE_WIDTH,
            TASK_CONSTANTS,
            TASK_INFO_ROWS,
        )

        self.spec, self.n, self.dt = spec, int(num_robots), float(dt)
        n = self.n
        field = spec.field
        self.obs_size = int(obs_size)
        self.nozzles = NozzleArray([_no_weeds()] * n, spec.nozzle_width, field)
        self._weed_mean = spec.weed_density * field.length * spec.weed_band_width  # a row's
        mean = self._weed_mean * field.n_rows
        self.nozzles.reserve(int(mean + 6.0 * math.sqrt(mean) + 8))  # rarely widened
        self.spraying = DropOnDemand(self.nozzles, dt, spec.nozzle_count,
                                     spec.detector_look_ahead, spec.detection_rate,
                                     spec.detector_latency_s, spec.latency_compensation,
                                     spec.spray_margin)
        self.damage = CropDamage(field, n, spec.track_width, a, spec.crop_half_width)
        self.damage.reset_rows(np.arange(n), np.zeros((n, 2)), np.zeros(n))
        self.noise = np.zeros((n, NOISE_WIDTH))  # the last step's random numbers
        self.base_theta = np.tile([1.0, 0.4, 0.2, 1.1, 0.2, 0.9], (n, 1))
        self.base_delta = np.zeros((n, 5))  # the episode's own delta (configured or drawn)
        self.drift = np.zeros((n, 3))  # OU states: delta_u, delta_omega, lateral slip
        self.gnss = np.zeros((n, 3))  # Gauss-Markov errors: x, y [m], psi [rad]
        self.outage = np.zeros((n, OUTAGE_WIDTH))  # GNSS outages (row_crop_kernels)
        rate = spec.gnss_outage_rate_hz
        outage_decay = math.exp(-dt / spec.gnss_outage_drift_time_s)
        self._outage_params = np.array([
            1.0 if rate else 0.0, 1.0 - math.exp(-rate * dt), spec.gnss_outage_s,
            outage_decay, math.sqrt(1.0 - outage_decay * outage_decay),
            spec.gnss_outage_drift_std, dt])
        self.prev_pose = np.zeros((n, 3))  # h, psi at the last step
        self.duration_s = spec.route.duration_s
        # the last step's outputs beside the core's (the observation, the task's info)
        self.obs = np.zeros((n, self.obs_size), dtype=np.float32)
        self.task_info = np.zeros((TASK_INFO_ROWS, n))
        self.success = np.zeros(n, dtype=bool)
        self._info_rows = np.zeros((4, n))
        # the compiled kernels' constant inputs
        self._geo = self.nozzles.geometry
        self._offsets = np.asarray(field.offsets, dtype=np.float64)
        self._edges = self.spraying.edges
        decay = math.exp(-dt / spec.drift_time_s)
        down = (-field.normal * spec.slope_slip_m_s_per_rad * spec.slope_rad
                if spec.slope_rad else np.zeros(2))
        start_kg, drop_kg = payload_line(spec.mass_full_kg, spec.tank_kg,
                                         spec.payload_change)
        self._plant_params = np.array([
            dt, self.duration_s, start_kg, drop_kg, decay,
            math.sqrt(1.0 - decay * decay), spec.drift_u_std, spec.drift_omega_std,
            spec.slip_std, 1.0 - math.exp(-spec.bump_rate_hz * dt), spec.bump_u_std,
            spec.bump_omega_std, 1.0 if spec.slope_rad else 0.0, down[0], down[1]])
        self._scale = _scale_line(float(spec.mass_full_kg))
        gnss_decay = math.exp(-dt / spec.gnss_time_s)
        self._gnss_std = np.array([spec.gnss_position_std, spec.gnss_position_std,
                                   spec.gnss_heading_std])
        self._mass_params = np.array([start_kg, drop_kg, self.duration_s])
        self.start_scale = theta_scale(np.array([start_kg]), spec.mass_full_kg)[0][:, None]
        """``(6, 1)``: theta at the route's start over the configured (full) theta."""
        constants = {
            "length": field.length, "half_width": self.nozzles.width / 2.0,
            "half_track": self.damage.track_width / 2.0,
            "crop_half_width": self.damage.row_half_width, "headland": field.headland,
            "side_margin": spec.field_margin, "gnss_decay": gnss_decay,
            "gnss_spread": math.sqrt(1.0 - gnss_decay * gnss_decay),
            "reward_weed_weight": spec.reward_weed_weight,
            "reward_damage_weight": spec.reward_damage_weight, "max_error": max_error,
            "duration_s": self.duration_s, "dt": self.dt}
        self._constants = np.array([float(constants[k]) for k in TASK_CONSTANTS])
        self._natives: Any = None  # numba.typed.List of the generators, by robot
        self._native_owners: list[np.random.Generator | None] = [None] * n
        self._persistent: Any = None  # of the compiled step (StepPersistent)
        self._persistent_weeds: Any = None  # the weeds' array it holds
        self._persistent_spray: Any = None  # and the spraying's (padded with the weeds)
        self._no_info = np.empty((0, n))  # no info columns from the vector step
        self._command = np.zeros((2, 1))  # the one robot's command (step_one)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_natives"] = None  # native handles do not pickle; rebuilt on first use
        state["_native_owners"] = [None] * self.n
        state["_persistent"] = state["_persistent_weeds"] = state["_persistent_spray"] = None
        return state

    # --------------------------------------------------------------- generators
    def generators(self, rngs: Sequence[np.random.Generator | None],
                   index: Any = None) -> Any:
        """The typed list the compiled calls draw from: robot i's slot holds ``rngs[i]``
        (every robot's generator, by robot). The slots of robots ``index`` are checked
        against ``rngs`` (a robot's generator is replaced only when it starts an
        episode, e.g. by ``reset(seed=...)``); all of them when the list is built."""
        if self._natives is None:
            from numba.typed import List

            natives = List()
            placeholder = np.random.default_rng(0)  # for robots without one yet
            for rng in rngs:
                natives.append(placeholder if rng is None else rng)
            natives[0] = natives[0]  # compiles the item assignment here, once
            self._natives = natives
            self._native_owners = list(rngs)
            return natives
        if index is not None:
            owners, natives = self._native_owners, self._natives
            for i in index:
                if owners[i] is not rngs[i]:
                    natives[i] = rngs[i]
                    owners[i] = rngs[i]
        return self._natives

    # ------------------------------------------------------------------ episodes
    def reset(self, index: np.ndarray, rngs: Sequence[np.random.Generator | None],
              starts: np.ndarray, columns: np.ndarray) -> None:
        """Start robots ``index`` (start states ``starts`` ``(k, 5)``; ``columns`` the
        plant's ``(13, N)`` parameter block, holding the episode's theta and delta) with
        new weeds and the stationary GNSS error from their generators (``rngs``: every
        robot's, by robot), nothing treated or damaged, realities at rest
        (:func:`rowbot_env.tasks.row_crop.row_crop_kernels.reset_robots`)."""
        from rowbot_env.tasks.row_crop.row_crop_kernels import draw_weed_counts, reset_robots

        index = np.asarray(index, dtype=np.intp).reshape(-1)
        natives = self.generators(rngs, index)
        self.outage[index] = 0.0  # every episode starts with the fix
        spec, nozzles, damage = self.spec, self.nozzles, self.damage
        counts = np.empty((len(index), spec.field.n_rows), dtype=np.int64)
        draw_weed_counts(natives, index, self._weed_mean, counts)
        if len(index):
            nozzles.reserve(int(counts.sum(axis=1).max()))
        assert damage._prev is not None and damage._inside is not None
        reset_robots(natives, index, counts,
                     np.ascontiguousarray(starts, dtype=np.float64).reshape(-1, 5),
                     columns, spec.field.length, spec.weed_band_width / 2.0, self._geo,
                     self._offsets, nozzles.xy, nozzles.row, nozzles.along, nozzles.valid,
                     nozzles.passed, nozzles.treated, nozzles.row_start,
                     nozzles.max_lateral, nozzles.tally, nozzles.total, self.gnss,
                     self._gnss_std, self.base_theta, self.base_delta, self.drift,
                     self.prev_pose, damage._prev, damage._inside, damage.events, damage.a,
                     damage.track_width / 2.0, damage.row_half_width)
        self.spraying.reset_rows(index, natives)  # after the weeds and GNSS draws

    def observe(self, index: np.ndarray, state: np.ndarray, command: np.ndarray,
                diverged: np.ndarray, table: np.ndarray, steps: np.ndarray,
                safe: float, body: bool = False) -> None:
        """After :meth:`reset` outside a step: the observation, the info and
        ``is_success`` (False) of robots ``index`` written into copies of the last
        step's (which may have been handed out), from the true states ``(5, N)``,
        commands ``(2, N)`` and the reference rows ``table[steps]``, ``body`` the
        observation's frame (``observation_frame="body"``)
        (:func:`rowbot_env.tasks.row_crop.row_crop_kernels.reset_outputs`)."""
        from rowbot_env.tasks.row_crop.row_crop_kernels import SPRAY_INFO_ROW, reset_outputs

        self.obs, self.task_info, self.success = (
            self.obs.copy(), self.task_info.copy(), self.success.copy())
        reset_outputs(np.asarray(index, dtype=np.intp).reshape(-1), state, command, diverged,
                      self.gnss, table, steps, safe, self._geo, self._offsets, self._edges,
                      self.spec.field.length, self.dt, self._mass_params, self.obs,
                      self._info_rows, self.nozzles.total, self.nozzles.tally,
                      self.damage.events, self.task_info, self.success, body)
        self.task_info[SPRAY_INFO_ROW:, index] = self.spraying.tally[index].T

    # --------------------------------------------------------------------- steps
    def step(self, core: Any, command: np.ndarray, reset: tuple[np.ndarray, Any] | None,
             episode_steps: int, rngs: Sequence[np.random.Generator | None]
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every robot's period in one compiled call
        (:func:`rowbot_env.tasks.row_crop.row_crop_kernels.step_task`, through
        :func:`rowbot_env.tasks.row_crop.row_crop_kernels.step_packed`) on the core
        (:class:`rowbot_env.simulation.core.BatchCore`) under ``command`` ``(2, N)``;
        the robots of ``reset = (index, starts)`` start an episode instead (their task
        state already reset by :meth:`reset`). Returns ``(obs, reward, terminated,
        truncated)`` (truncated at ``episode_steps``) and keeps the observation, the
        task's info and ``is_success``; the core keeps the tracking outputs."""
        n = self.n
        persistent = self._step_persistent(core, rngs)
        state, block, steps, moving = core.step_inputs(command, reset)
        rows, row_of = core.reference_rows(steps)
        outputs = core.new_outputs(n)
        obs = np.empty((n, self.obs_size), dtype=np.float32)
        reward = np.empty(n)
        ends = np.empty((3, n), dtype=np.bool_)  # terminated, truncated, is_success
        task_info = np.empty(self.task_info.shape)
        _compiled_step()(state, core.heading, block, moving, core.steps, steps, row_of, rows,
                         episode_steps, *outputs, obs, reward, ends, task_info, persistent,
                         self._no_info)
        core.store(outputs, steps)
        self.obs, self.task_info, self.success = obs, task_info, ends[2]
        return obs, reward, ends[0], ends[1]

    def step_one(self, core: Any, action: Any, episode_steps: int,
                 rngs: Sequence[np.random.Generator | None]
                 ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The single environment's ``step`` (``RowCropEnv.step``, through
        :meth:`rowbot_env.tasks.row_crop.row_crop_task.RowCropTask.step_one`) on the
        one-robot ``core``: the :meth:`step` of its one robot under
        ``action`` (two finite numbers, checked as the figure eight checks them), with
        Gymnasium's return values built directly from the compiled call's outputs: the
        observation ``(D,)`` (a fresh array), the reward, ``terminated`` and
        ``truncated`` as Python scalars and the info dict (its arrays views of one fresh
        array the compiled call filled,
        :func:`rowbot_env.tasks.row_crop.row_crop_kernels.fill_info_columns`). The same
        numbers as :meth:`step` followed by the core's ``info_columns``, without the
        batch's masks and about 20 NumPy calls."""
        command = self._command
        command[0, 0], command[1, 0] = check_scalar_action(action)
        persistent = self._step_persistent(core, rngs)
        old_steps = core.steps
        step = int(old_steps[0]) + 1
        steps = np.array((step,))  # int64, as old_steps + 1
        rows = core.reference_table.table
        row_of = steps
        if step >= len(rows):  # the table grows (or the robot is past it)
            rows, row_of = core.reference_rows(steps)
        outputs = (np.empty((STEP_ROWS, 1)), np.empty((2, 1)),
                   np.empty((1, core.layout.size), dtype=np.float32), np.empty((6, 1)),
                   np.empty(1), np.empty(1))
        obs = np.empty((1, self.obs_size), dtype=np.float32)
        reward = np.empty(1)
        ends = np.empty((3, 1), dtype=np.bool_)  # terminated, truncated, is_success
        task_info = np.empty(self.task_info.shape)
        columns = np.empty((INFO_ROWS, 1))
        _compiled_step()(core._state_block, core.heading, command, core._moving_all,
                         old_steps, steps, row_of, rows, episode_steps, *outputs,
                         obs, reward, ends, task_info, persistent, columns)
        core.store(outputs, steps)
        self.obs, self.task_info, self.success = obs, task_info, ends[2]
        info = info_dict(step * core.dt, float(outputs[4][0]),
                         columns[:, 0] if core.report_plant else columns[:13, 0],
                         bool(outputs[0][7, 0] > 0.0))
        info.update(zip(INFO_KEYS, task_info[:, 0].tolist()))
        terminated, truncated, info["is_success"] = ends[:, 0].tolist()
        return obs[0], float(reward[0]), terminated, truncated, info

    def _step_persistent(self, core: Any, rngs: Sequence[np.random.Generator | None]) -> Any:
        """The compiled step's arguments after its per-step ones (arrays updated in place:
        the robots' task state, the core's plant; and constants) as one
        :class:`rowbot_env.tasks.row_crop.row_crop_kernels.StepPersistent`, built on first
        use and again when the weeds' arrays were widened (or after unpickling)."""
        persistent = self._persistent
        if (persistent is None or self._persistent_weeds is not self.nozzles.xy
                or self._persistent_spray is not self.spraying.seen):
            from rowbot_env.tasks.row_crop.row_crop_kernels import StepPersistent

            persistent = self._persistent = StepPersistent(
                *self._persistent_arguments(core, rngs))
            self._persistent_weeds = self.nozzles.xy
            self._persistent_spray = self.spraying.seen  # padded with the weeds (fit)
        return persistent

    def _persistent_arguments(self, core: Any, rngs: Sequence[np.random.Generator | None]
                              ) -> tuple[Any, ...]:
        """The arguments of the compiled step after its per-step ones
        (:data:`rowbot_env.tasks.row_crop.row_crop_kernels.PERSISTENT_ARGUMENTS`, in
        that order): arrays updated in place (the robots' task state, the core's plant)
        and constants."""
        plant, nozzles, damage, spraying = core.plant, self.nozzles, self.damage, self.spraying
        limit, neg_error_scale, effort_u, effort_w, worst, safe, body = core.step_parameters
        return (self.generators(rngs), self.noise, self.base_theta, self.base_delta,
                self.drift, self._plant_params, self._scale[0], self._scale[1],
                plant.columns, plant.substeps, limit, plant.coefficients, plant.a,
                plant.substep_s, neg_error_scale, effort_u, effort_w, worst, safe, body,
                self._constants, self.prev_pose, self._geo, self._offsets, self._edges,
                nozzles.xy, nozzles.along, nozzles.row_start, nozzles.max_lateral,
                nozzles.passed, nozzles.treated, nozzles.tally, damage.events,
                nozzles.total, damage._prev, damage._inside, self.gnss, self._gnss_std,
                self._mass_params, self._info_rows, self.outage, self._outage_params,
                spraying.detectable, spraying.seen, spraying.hit, spraying.pending,
                spraying.n_pending, spraying.params, spraying.tally)

    @property
    def info(self) -> dict[str, np.ndarray]:
        """The task's numbers of ``info`` after the last step or reset, ``(N,)`` each
        (:data:`INFO_KEYS` and ``is_success``): views of arrays no later step or reset
        writes into."""
        info = dict(zip(INFO_KEYS, self.task_info))
        info["is_success"] = self.success
        return info


_STEP: list[Any] = []  # the compiled step, once imported (Numba is imported on first use)


def _compiled_step() -> Any:
    """:func:`rowbot_env.tasks.row_crop.row_crop_kernels.step_packed` (imported on first
    use: ``import rowbot_env`` stays free of Numba)."""
    if not _STEP:
        from rowbot_env.tasks.row_crop.row_crop_kernels import step_packed

        _STEP.append(step_packed)
    return _STEP[0]


def _no_weeds() -> Any:
    from rowbot_env.tasks.row_crop.spray import Weeds

    return Weeds(np.zeros((0, 2)), np.zeros(0, dtype=int), np.zeros(0), np.zeros(0))
