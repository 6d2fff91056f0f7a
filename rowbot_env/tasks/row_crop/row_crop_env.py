"""``RowBot/RowCrop-v0`` and ``-v1``: follow the crop rows, turn at the headland, put the nozzles on
every weed. The task object (:class:`rowbot_env.tasks.row_crop.row_crop_task.RowCropTask`)
holds the task for N robots on the one simulation core; the single and the vector
environment both run it, by the one rule of every task (:mod:`rowbot_env.envs.tracking_task`),
so the two share every line of the task (and the vector env equals N single envs)."""

from __future__ import annotations

from typing import Any

from rowbot_env.envs.tracking_env import TaskAttributes, TrackingEnv
from rowbot_env.envs.vector_env import TrackingVectorEnv
from rowbot_env.tasks.row_crop.realities import RowCropSpec, RowCropState
from rowbot_env.tasks.row_crop.row_crop_task import (
    END_MARGIN_STEPS,
    ROWCROP_FIELDS,
    RowCropTask,
    rowcrop_defaults,
)

__all__ = ["END_MARGIN_STEPS", "ROWCROP_FIELDS", "RowCropAttributes", "RowCropEnv",
           "RowCropVectorEnv", "rowcrop_defaults"]


class RowCropAttributes(TaskAttributes):
    """What the row-crop environments (single and vector) add to the tracking ones, read
    from their task object."""

    tracking_task: RowCropTask

    @property
    def route(self) -> Any:
        """The route (:class:`rowbot_env.tasks.row_crop.route.RowRoute`)."""
        return self.tracking_task.field_spec.route

    @property
    def field_spec(self) -> RowCropSpec:
        """The checked row-crop keywords, the field and the route."""
        return self.tracking_task.field_spec

    @property
    def rowcrop(self) -> RowCropState:
        """The task's state of the robots (weeds, nozzles, damage, realities)."""
        return self.tracking_task.rowcrop


class RowCropVectorEnv(RowCropAttributes, TrackingVectorEnv):
    """``RowBot/RowCrop-v0`` for N robots at once; see :class:`RowCropEnv` for the task
    and :class:`rowbot_env.envs.vector_env.TrackingVectorEnv` for the vector API (the
    arguments, autoreset)."""

    task_class = RowCropTask


class RowCropEnv(RowCropAttributes, TrackingEnv):
    """
    ## Description

    The task the paper's robot exists for (sec. I): a differential-drive field robot
    (eq. 1, the paper's theta, the "slow" motor controller) drives along the crop rows
    of a field at a working speed, turns at the headland into the next row, and sprays
    weeds with a drop-on-demand nozzle array only slightly wider than the row, while it
    gets lighter as the tank empties (theta changes through eq. 2). The reference
    h_d(t) is the route (:class:`rowbot_env.tasks.row_crop.route.RowRoute`: row centre lines joined by
    continuous-curvature U-turns, speed lowered in the turns within the command and
    acceleration limits), so every tracking controller runs on it unchanged.

    The field's realities are on by default (see :mod:`rowbot_env.tasks.row_crop.realities`): the tank
    (30 kg of 150 kg used over the route), a slow drift of delta_u, delta_omega and the
    lateral slip (eq. 3), bumps, and RTK-GNSS errors of about 1 cm and 5 mrad on the
    observation (never on the true state in ``info``). Set ``tank_kg``,
    ``drift_u_std``, ``drift_omega_std``, ``slip_std``, ``bump_rate_hz``,
    ``gnss_position_std``, ``gnss_heading_std`` to 0 for the clean task; ``slope_rad``
    adds a lateral slope.

    ## Action Space

    As ``RowBot/FigureEight-v0``: ``[u_ref (m/s), omega_ref (rad/s)]`` in the command box.

    ## Observation Space

    The figure eight's layout (its fields measured through the RTK-GNSS errors) followed
    by ``row_lateral_error`` [m] and ``spraying`` [-]: ``Box(-inf, inf, (14 + 2 K,),
    float32)``; the slices are in ``env.unwrapped.observation_layout``. On ``-v1`` the
    tracking fields are those of ``RowBot/FigureEight-v1`` (body frame, heading relative
    to the reference), so the observation is the same on a field turned or moved
    anywhere; ``row_lateral_error`` and ``spraying`` are the same on both.

    ## Rewards

    The figure eight's tracking reward ``exp(-e / e_s) - effort`` (e from h_d(t)) plus
    ``reward_weed_weight`` (1.0) per weed treated in the step minus
    ``reward_damage_weight`` (5.0) per wheel entering a crop row.

    ## Starting State

    At the start of row 0, h within ``start_position_std`` (0.02 m) and the heading
    within ``start_heading_std`` (0.03 rad) of the route, at rest; the weeds (Poisson,
    ``weed_density`` per m^2 in a ``weed_band_width`` band along each row) drawn from
    the same seeded generator, as the drift, the bumps and the GNSS errors.

    ## Episode End

    Terminated when the last row is done (the route's end), or early when h leaves the
    field (``field_margin`` beyond its edges), the tracking error passes ``max_error``
    (1.0 m) or the state diverges. Truncated ``END_MARGIN_STEPS`` after the route's end
    (``episode_steps``, derived from the route: nothing to compute when the field
    changes).

    ## Info

    The tracking info of the figure eight (true state, reference, command, plant, ...)
    and ``weeds_total``, ``weeds_passed``, ``weeds_treated``, ``weeds_missed``,
    ``crop_damage`` (events so far), ``row`` (-1 in the headland), ``lateral_error``
    (true signed offset from the row centre in a row, 0 in the headland), ``spraying``,
    ``mass_kg``, the drop-on-demand spraying's ``weeds_detected``, ``weeds_hit``,
    ``sprayed_area`` and ``broadcast_area`` [m^2] (so far;
    :class:`rowbot_env.tasks.row_crop.spray.DropOnDemand`, docs/herbicide.md) and
    ``is_success`` (True at the step that ends the route on the field; the key
    Stable-Baselines3's ``EvalCallback`` reads for its success rate).

    ## Arguments

    The tracking keywords of ``RowBot/FigureEight-v0`` except ``trajectory`` (the route
    is the task's) and :func:`rowbot_env.tasks.row_crop.realities.rowcrop_config`'s: ``field`` (None: 4
    rows of 10 m, 0.75 m apart, 2 m headland; a :class:`rowbot_env.CropField`; or a dict
    of ``CropField.regular`` keywords), ``field_seed``, ``working_speed``, ``turn``,
    the weeds, nozzle, wheels and realities, the reward weights, ``observation_frame``
    and ``wheel_row_clearance`` (None on -v0; 0.05 m on -v1: a field or track on which
    a wheel would drive within ``crop_half_width`` + 0.05 m of a row line, with h on a
    row's centre line, is refused with a message naming the track, the spacing and the
    valid tracks; the default field and track pass).

    The levels' keywords (issue 17, docs/levels.md; each off by default, so the ids'
    default episodes are unchanged): ``payload_change`` ("empties", the default: the
    robot's mass falls from ``mass_full_kg`` by ``tank_kg`` over the route; "fills": it
    rises by ``tank_kg`` to ``mass_full_kg``; ``tank_kg`` may be any fraction of
    ``mass_full_kg`` below 1, theta following eq. 2); ``row_speed_profile`` (None, or K
    >= 2 factors of ``working_speed`` at equally spaced points from each row's entry to
    its exit, each product up to the command limit, the ramps between them within the
    route's acceleration margin:
    :class:`rowbot_env.tasks.row_crop.route.RowRoute`); ``gnss_outage_rate_hz`` (0: none;
    up to 1 /s: RTK correction outages starting at this Poisson rate, each lasting
    ``gnss_outage_s``, 300 s, from 0.05 to 7200 s, while the measured position drifts
    like dead reckoning: ``gnss_outage_drift_std``, 1.5e-4 m/s, from 0 to 0.1, and
    ``gnss_outage_drift_time_s``, 480 s, from 1 to 1e5, calibrated to the published
    figures: 1-5 cm after 1-5 min, 5-9 cm after 6-10 min, 10-15 cm after 11-20 min;
    :mod:`rowbot_env.tasks.row_crop.realities`).

    ## Version History

    * Both versions: the info gained the drop-on-demand spraying's counts (issue 17:
      ``weeds_detected``, ``weeds_hit``, ``sprayed_area``, ``broadcast_area``; keywords
      ``nozzle_count``, ``detector_look_ahead``, ``detection_rate``,
      ``detector_latency_s``, ``latency_compensation``, ``spray_margin``). No new
      version: observation, reward, dynamics and episode end are unchanged, and at the
      default ``detection_rate`` of 1 (and at 0) the detector draws nothing, so every
      seed gives the episode it gave before (tested against ``detection_rate=0``). A
      rate strictly between 0 and 1 draws one uniform per weed at reset, after the
      weeds and the GNSS error: the weeds stay, the later draws (drift, bumps, GNSS) move.
    * Curved rows (issue 17): ``field`` may be a curved :class:`CropField` (``curve``:
      row 0's centre line a spline, every row its parallel curve; the field frame
      curvilinear, the lateral error the normal distance from the row's curve) or a
      dict of ``CropField.sinusoidal`` keywords; the level ``RowBot/RowCropCurved-v1``
      is -v1 on such a field. No new version of -v0 / -v1: a straight field (every
      default) gives bit for bit the episodes it gave before (the straight code is
      unchanged; tested), and a curved field was refused before.
    * v1: the observation is invariant to the field's orientation and position
      (``observation_frame="body"``, as ``RowBot/FigureEight-v1``; issue 17: the direct
      agents trained on -v0 failed at every heading but the ones they were trained at),
      and a field whose rows the wheels would drive on is refused
      (``wheel_row_clearance=0.05``; with the 1.0 m track and rows 0.5 m apart every
      controller damaged the crop 6 times a run, measured). Dynamics, reward, episode
      end and info unchanged: on the default field the baselines equivariant to rotations
      drive the same episodes as on -v0; eq. 8 is evaluated in the body frame
      (:class:`rowbot_baselines.kinematic.KinematicController`).
    * v0: kept registered and unchanged (issue 17's decision, docs/learned_agents.md
      "The -v0 ids and their agents"): the -v0 agents were trained on it and see only
      its observation; their -v1 twins (``<name>_v1``) train on -v1. Initial version. (The task now runs on compiled kernels with the same numbers:
      equal counts, rewards and true state on a recorded episode; the observation within
      one float32 ulp, since the GNSS error now enters the measured pose before the
      observation is rounded. Not a new version: no definition changed.)
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012
    task_class = RowCropTask
