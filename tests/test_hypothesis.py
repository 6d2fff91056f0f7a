"""Issue 9: property tests of the core over random valid configurations.

Random robots (theta near the published presets, the stiff ones included, or with
large couplings theta3, theta5 that can run away), dynamics presets, control periods
in [0.01, 0.2] s, trajectories, domain randomisation, random starts, random and
bang-bang command sequences and random resets. Properties: every observation and
reward is finite, every info number is finite unless the episode terminated with
``info["diverged"]``; the native vector env equals Gymnasium's ``SyncVectorEnv`` of
single envs.

The budget is fixed (``derandomize=True``: the same examples on every run, about ten
seconds here). ``ROWBOT_HYPOTHESIS_PROFILE=long`` runs a longer, randomised search
(1500 examples a test, three to five minutes on 2 cores).
"""

from __future__ import annotations

import math
import re
import os

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st
from test_vector import assert_close

from rowbot_env import DYNAMICS_PRESETS, FIGURE_EIGHT_ID, THETA_PRESETS

settings.register_profile(
    "rowbot-ci", max_examples=150, deadline=None, derandomize=True, database=None,
    suppress_health_check=[HealthCheck.too_slow], print_blob=True)
settings.register_profile(
    "rowbot-long", max_examples=1500, deadline=None, derandomize=False, database=None,
    suppress_health_check=[HealthCheck.too_slow], print_blob=True)
PROFILE = os.environ.get("ROWBOT_HYPOTHESIS_PROFILE", "ci")
if PROFILE not in ("ci", "long"):
    raise ValueError(f"ROWBOT_HYPOTHESIS_PROFILE must be 'ci' or 'long', got {PROFILE!r}")
SETTINGS = settings.get_profile(f"rowbot-{PROFILE}")  # these tests only, not a global load
STEPS = 60 if PROFILE == "ci" else 250

PRESETS = ["paper", "pioneer3dx", "pioneer3dx_laser", "pioneer2", "wheelchair_55kg",
           "wheelchair_125kg", "khepera3"]
STIFF = ["wheelchair_55kg", "khepera3"]


# theta3 < 0 < theta5: a reversing robot's yaw rate and speed feed each other (the
# runaways the fuzzing of issue 9 found).
runaway_thetas = st.tuples(st.floats(0.3, 2.0), st.floats(0.015, 0.1), st.floats(-1.0, -0.2),
                           st.floats(0.3, 1.0), st.floats(0.2, 1.0), st.floats(0.3, 1.0))


@st.composite
def thetas(draw):
    """theta near a preset (stiff ones twice as likely), with large couplings, or prone
    to run away."""
    branch = draw(st.integers(0, 3))
    if branch == 0:  # theta3, theta5 large: where the fuzzing of item 4 found runaways
        return (draw(st.floats(0.05, 2.0)), draw(st.floats(0.015, 1.0)),
                draw(st.floats(-1.0, 1.0)), draw(st.floats(0.3, 2.0)),
                draw(st.floats(-1.0, 1.0)), draw(st.floats(0.3, 2.0)))
    if branch == 1:
        return draw(runaway_thetas)
    base = np.array(THETA_PRESETS[draw(st.sampled_from(PRESETS + STIFF))])
    scale = draw(st.lists(st.floats(0.7, 1.3), min_size=6, max_size=6))
    return tuple(float(v) for v in base * np.array(scale))


disturbances = st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.just(0.0),
                         st.floats(-0.3, 0.3), st.floats(-0.3, 0.3))


@st.composite
def configs(draw):
    """A valid ``gym.make`` configuration."""
    config = {"theta": draw(thetas()),
              "dynamics": draw(st.sampled_from([None, *DYNAMICS_PRESETS])),
              "dt": draw(st.floats(0.01, 0.2)),
              "trajectory": draw(st.sampled_from(["figure_eight", "circle", "line"])),
              "max_error": draw(st.floats(0.2, 3.0)),
              "episode_steps": draw(st.integers(5, 80)),
              "preview_steps": draw(st.integers(0, 4))}
    if draw(st.booleans()):
        config["disturbance"] = draw(disturbances)
    if draw(st.booleans()):  # domain randomisation
        if draw(st.booleans()):  # else the spread is around the configured theta
            config["theta_choices"] = draw(st.lists(st.sampled_from(PRESETS), min_size=1,
                                                    max_size=3))
        config["theta_spread"] = draw(st.floats(0.0, 0.4))
        config["dynamics_choices"] = draw(st.lists(st.sampled_from(list(DYNAMICS_PRESETS)),
                                                   min_size=1, max_size=3))
        low = np.array(draw(disturbances))
        config["disturbance_range"] = (tuple(-abs(low)), tuple(abs(low)))
    return config


starts = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-4.0, 4.0),
                   st.floats(-3.0, 3.0), st.floats(-8.0, 8.0))


random_commands = st.tuples(st.just("act"), st.tuples(st.floats(-1.3, 1.3),
                                                     st.floats(-1.3, 1.3)), st.just(1))
bang_bang = st.tuples(st.just("act"), st.tuples(st.sampled_from([-1.2, 1.2]),
                                                st.sampled_from([-1.2, 1.2])),
                      st.integers(1, 40))
resets = st.tuples(st.just("reset"), st.one_of(st.none(), st.integers(0, 2**16), starts),
                   st.just(1))


def schedules(steps):
    """At most ``steps`` events: a command ``(u, omega)`` as a fraction of the limits
    (random, or bang-bang held for up to 40 steps, a little past the box), or a reset
    (seeded, unseeded, or from an exact start), rarer than commands."""
    chunk = st.one_of(random_commands, random_commands, bang_bang, bang_bang, bang_bang,
                      resets)
    return st.lists(chunk, min_size=3, max_size=steps).map(
        lambda chunks: [(kind, value) for kind, value, hold in chunks
                        for _ in range(hold)][:steps])


def numbers(info, diverged):
    """Every number of an info (recursively), but the raw state of a diverged robot and
    the acceleration limits (``inf`` is "no limit")."""
    out = []
    for key, value in info.items():
        if key in ("accel_limit",) or (key == "state" and diverged):
            continue
        out.extend(numbers(value, diverged) if isinstance(value, dict)
                   else np.ravel(np.asarray(value, dtype=np.float64)).tolist())
    return out


def check_outputs(obs, reward, terminated, info):
    assert np.all(np.isfinite(obs)), obs
    assert math.isfinite(reward), reward
    diverged = info["diverged"]
    assert isinstance(diverged, bool)
    if diverged:
        assert terminated
    assert all(math.isfinite(v) for v in numbers(info, diverged)), info
    if "plant" in info:  # reported when the plant is randomised
        assert np.all(info["plant"]["accel_limit"] > 0)


def reset(env, what):
    if what is None or isinstance(what, int):
        return env.reset(seed=what)
    return env.reset(options={"state": list(what)})


def run_schedule(env, first, seed, events):
    """Reset (from ``first``, else with ``seed``), then play ``events``, resetting after
    each episode; every output checked by :func:`check_outputs`."""
    u_max, omega_max = env.unwrapped.command_limit
    obs, info = env.reset(seed=seed) if first is None else reset(env, first)
    check_outputs(obs, 0.0, info["diverged"], info)
    for kind, value in events:
        if kind == "reset":
            obs, info = reset(env, value)
            check_outputs(obs, 0.0, info["diverged"], info)
            continue
        obs, reward, terminated, truncated, info = env.step(
            np.array([value[0] * u_max, value[1] * omega_max]))
        check_outputs(obs, reward, terminated, info)
        assert info["command"][0] == max(-u_max, min(u_max, value[0] * u_max))
        if terminated or truncated:
            event("diverged" if info["diverged"] else "ended")
            obs, info = env.reset()
            check_outputs(obs, 0.0, info["diverged"], info)


# The reproduction of issue 9, item 4, at a control period of the search's range.
RUNAWAY = {"theta": (1.0, 0.015, -0.4, 0.53, 0.38, 0.76), "dynamics": "paper", "dt": 0.2,
           "trajectory": "line", "max_error": 3.0, "episode_steps": 80, "preview_steps": 2}


@SETTINGS
@given(config=configs(), first=st.one_of(st.none(), starts), seed=st.integers(0, 2**16),
       events=schedules(STEPS))
@example(config=RUNAWAY, first=(0.0,) * 5, seed=0, events=[("act", (-1.0, 0.87))] * 10)
def test_every_output_is_finite_or_the_episode_diverged(config, first, seed, events):
    run_schedule(gym.make(FIGURE_EIGHT_ID, **config), first, seed, events)


@SETTINGS
@given(theta=runaway_thetas, dt=st.floats(0.01, 0.2), dynamics=st.sampled_from([None, "fast"]),
       first=st.one_of(st.none(), starts), events=schedules(STEPS))
def test_runaway_prone_plants_end_with_diverged_and_finite_outputs(theta, dt, dynamics,
                                                                   first, events):
    # Reversing commands on a long leash let the runaways grow.
    env = gym.make(FIGURE_EIGHT_ID, theta=theta, dt=dt, dynamics=dynamics,
                   trajectory="line", max_error=1e3)
    reversing = [(kind, (-abs(v[0]), v[1]) if kind == "act" else v) for kind, v in events]
    run_schedule(env, first, 0, reversing)


@SETTINGS
@given(config=configs(), mode=st.sampled_from([AutoresetMode.NEXT_STEP,
                                               AutoresetMode.SAME_STEP]),
       n=st.integers(1, 3), seed=st.integers(0, 2**16), events=schedules(STEPS // 2))
@example(config=RUNAWAY, mode=AutoresetMode.SAME_STEP, n=2, seed=0,
         events=[("act", (-1.0, 0.87))] * 10)
@example(config=RUNAWAY, mode=AutoresetMode.NEXT_STEP, n=3, seed=0,
         events=[("act", (-1.0, 0.87))] * 10)
def test_the_vector_env_equals_single_envs(config, mode, n, seed, events):
    ours = gym.make_vec(FIGURE_EIGHT_ID, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode=mode, **config)
    theirs = gym.make_vec(FIGURE_EIGHT_ID, num_envs=n, vectorization_mode="sync",
                          vector_kwargs={"autoreset_mode": mode}, **config)
    assert_close(ours.reset(seed=seed), theirs.reset(seed=seed))
    scale = np.array(ours.unwrapped.command_limit)
    jitter = np.random.default_rng(seed).uniform(0.5, 1.0, (len(events), n))  # per robot
    diverged = 0
    for k, (kind, value) in enumerate(events):
        if kind == "reset":
            if value is None or isinstance(value, int):
                assert_close(ours.reset(seed=value), theirs.reset(seed=value))
            else:  # an exact start per robot
                state = np.array([value] * n)
                options = {"state": state}
                obs, info = ours.reset(options=options)
                expected = [env.reset(options={"state": s}) for env, s in
                            zip(theirs.envs, state)]
                for i, (obs_i, info_i) in enumerate(expected):
                    np.testing.assert_allclose(obs[i], obs_i, rtol=0, atol=1e-9)
                    assert ("plant" in info) == ("plant" in info_i)
                    if "plant" in info:
                        np.testing.assert_array_equal(info["plant"]["theta"][i],
                                                      info_i["plant"]["theta"])
                ours.reset(seed=seed + 1)  # both back in step for the next events
                theirs.reset(seed=seed + 1)
            continue
        actions = np.outer(jitter[k], value) * scale
        first, second = ours.step(actions), theirs.step(actions)
        assert_close(first, second)
        obs, reward, terminated = first[0], first[1], first[2]
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        info = first[4]
        ended = info.get("final_info", info)["diverged"]  # SAME_STEP: in the final info
        assert np.all(terminated[ended])
        diverged += int(np.sum(ended))
        if terminated.any():
            event("diverged" if ended.any() else "terminated")
    if config is RUNAWAY:
        assert diverged >= n  # the examples of item 4 do run away


# Issue 19, Bars: random valid row-crop configurations (wide and narrow rows, slow and
# fast working speeds, row counts and lengths, headlands, slopes) all build and run to
# their end. The route refuses a headland too short for its speed ramps and turns with a
# message naming the depth it needs; the example then uses that depth plus the drawn
# extra, so that every example is built and run.
ROWCROP_SETTINGS = settings(SETTINGS, max_examples=12 if PROFILE == "ci" else 200)
_NEEDS_HEADLAND = re.compile(r"the route needs a headland of ([0-9.]+) m")


@st.composite
def rowcrop_configs(draw):
    spacing = draw(st.floats(0.3, 3.0))
    speed = draw(st.floats(0.05, 0.8))
    field = {"n_rows": draw(st.integers(1, 3)), "spacing": spacing,
             "length": draw(st.floats(0.5, 3.0)) * min(1.0, 4 * speed),
             "headland": draw(st.floats(1.5, 6.0))}
    return {"field": field, "working_speed": speed,
            "slope_rad": draw(st.sampled_from([0.0, 0.02, 0.1])),
            "extra": draw(st.floats(0.0, 1.0))}


@ROWCROP_SETTINGS
@given(config=rowcrop_configs(), seed=st.integers(0, 2**16))
def test_random_valid_row_crop_fields_run_to_their_end(config, seed):
    import rowbot_baselines

    from rowbot_env import ROW_CROP_ID

    config = dict(config)
    extra = config.pop("extra")
    try:
        env = gym.make(ROW_CROP_ID, **config)
    except ValueError as why:
        found = _NEEDS_HEADLAND.search(str(why))
        if found is None:
            raise
        event("headland enlarged to the route's need")
        config["field"] = {**config["field"], "headland": float(found.group(1)) + 0.01 + extra}
        env = gym.make(ROW_CROP_ID, **config)
    obs, _ = env.reset(seed=seed)
    policy = rowbot_baselines.make("kinematic", env)
    route_steps = math.ceil(env.unwrapped.route.duration_s / env.unwrapped.dt)
    for step in range(1, 2 * route_steps + 100):
        obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0])
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if terminated or truncated:
            break
    else:
        raise AssertionError(f"{config}: no end after {step} steps")
    event("diverged" if info["diverged"] else "terminated" if terminated else "truncated")
