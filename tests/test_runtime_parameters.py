"""Issue 9, items 1 and 2: robot parameters are run-time inputs of the batched core.

Per-robot theta, acceleration limits and delta (domain randomisation drawn at every
reset from the seeded generator, or ``core.set_plant`` between steps) give the vector
env the same numbers as single envs; the Numba and NumPy integrators the same bits;
and nothing is compiled to or loaded from a file."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from rowbot_env import DYNAMICS_PRESETS, FIGURE_EIGHT_ID, THETA_PRESETS, RobotModel
from rowbot_env.simulation.dynamics import STEP_ROWS, Plant, make_integrator, rk4

ROOT = Path(__file__).resolve().parents[1]
DISTURBANCE = ([-0.02, -0.01, 0.0, -0.2, -0.3], [0.02, 0.01, 0.0, 0.2, 0.3])
RANDOMISED = {"theta_choices": ["paper", "pioneer3dx", "wheelchair_55kg", "khepera3"],
              "theta_spread": 0.2, "dynamics_choices": ["paper", "slow", "fast"],
              "disturbance_range": DISTURBANCE}
SHORT = {"max_error": 0.3, "episode_steps": 40}  # several episodes per robot in a test
PLANT_KEYS = ("theta", "accel_limit", "disturbance")


def native(n, mode=AutoresetMode.NEXT_STEP, **kwargs):
    return gym.make_vec(FIGURE_EIGHT_ID, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode=mode, **kwargs)


def actions(n, steps, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1.2, 1.2, (n, 2)) * [1.0, 3.0] for _ in range(steps)]


def plant_of(info, i=None):
    plant = info["plant"]
    return tuple(np.array(plant[k] if i is None else plant[k][i]) for k in PLANT_KEYS)


def assert_same_plant(a, b):
    for x, y, key in zip(a, b, PLANT_KEYS):
        np.testing.assert_array_equal(x, y, err_msg=key)


# ------------------------------------------------- vector env == single envs
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("options", [{"theta_spread": 0.3}, RANDOMISED],
                         ids=["theta_spread", "everything"])
def test_vector_env_equals_single_envs_seeded_s_plus_i(mode, options):
    n, seed = 4, 11
    venv = native(n, mode, **SHORT, **options)
    singles = [gym.make(FIGURE_EIGHT_ID, **SHORT, **options) for _ in range(n)]
    obs, info = venv.reset(seed=seed)
    for i, env in enumerate(singles):
        obs_i, info_i = env.reset(seed=seed + i)
        np.testing.assert_allclose(obs[i], obs_i, rtol=0, atol=1e-9)
        assert_same_plant(plant_of(info, i), plant_of(info_i))
    pending = np.zeros(n, dtype=bool)  # NEXT_STEP: reset at this step
    episodes = 0
    for a in actions(n, 120):
        obs, reward, terminated, truncated, info = venv.step(a)
        for i, env in enumerate(singles):
            if pending[i]:  # the single env's own reset, continuing its generator
                obs_i, info_i = env.reset()
                reward_i, ended = 0.0, False
            else:
                obs_i, reward_i, term_i, trunc_i, info_i = env.step(a[i])
                ended = term_i or trunc_i
                assert (terminated[i], truncated[i]) == (term_i, trunc_i)
                if ended and mode is AutoresetMode.SAME_STEP:
                    np.testing.assert_allclose(info["final_obs"][i], obs_i, rtol=0, atol=1e-9)
                    assert_same_plant(plant_of(info["final_info"], i), plant_of(info_i))
                    obs_i, info_i = env.reset()
            np.testing.assert_allclose(obs[i], obs_i, rtol=0, atol=1e-9)
            assert reward[i] == pytest.approx(reward_i, abs=1e-9)
            np.testing.assert_allclose(info["state"][i], info_i["state"], rtol=0, atol=1e-9)
            assert_same_plant(plant_of(info, i), plant_of(info_i))
            pending[i] = ended and mode is AutoresetMode.NEXT_STEP
            episodes += ended
    assert episodes >= 2 * n  # the autoresets (and their plant draws) were exercised


# ------------------------------------------------------------ redrawn plants
def test_plants_are_redrawn_at_every_reset_and_autoreset_and_fixed_within_an_episode():
    n = 3
    venv = native(n, **SHORT, **RANDOMISED)
    _, info = venv.reset(seed=0)
    current = [plant_of(info, i) for i in range(n)]
    seen = {i: [current[i][0].tobytes()] for i in range(n)}
    ended = np.zeros(n, dtype=bool)
    for a in actions(n, 150, seed=1):
        _, _, terminated, truncated, info = venv.step(a)
        for i in range(n):
            plant = plant_of(info, i)
            if ended[i]:  # this step was robot i's autoreset: a new plant
                assert not np.array_equal(plant[0], current[i][0])
                seen[i].append(plant[0].tobytes())
            else:
                assert_same_plant(plant, current[i])
            current[i] = plant
        ended = terminated | truncated
    assert all(len(v) >= 3 for v in seen.values())
    _, info = venv.reset()  # an explicit reset draws again too
    for i in range(n):
        assert not np.array_equal(plant_of(info, i)[0], current[i][0])


def test_plants_are_drawn_from_the_seed_bit_for_bit():
    def plants(env, seeds):
        return [np.concatenate([np.ravel(p) for p in plant_of(env.reset(seed=s)[1])])
                for s in seeds]

    seeds = [3, None, None, 3, 7, None]
    first = plants(gym.make(FIGURE_EIGHT_ID, **RANDOMISED), seeds)
    second = plants(gym.make(FIGURE_EIGHT_ID, **RANDOMISED), seeds)
    for a, b in zip(first, second):
        assert a.tobytes() == b.tobytes()
    assert first[0].tobytes() == first[3].tobytes()  # reseeding repeats the plant
    assert first[0].tobytes() != first[1].tobytes() != first[2].tobytes()
    venv = native(2, **RANDOMISED)
    v1 = plant_of(venv.reset(seed=3)[1])
    v2 = plant_of(native(2, **RANDOMISED).reset(seed=3)[1])
    assert_same_plant(v1, v2)
    assert_same_plant(tuple(p[0] for p in v1), plant_of(gym.make(
        FIGURE_EIGHT_ID, **RANDOMISED).reset(seed=3)[1]))


def test_without_randomisation_every_episode_gets_the_configured_plant():
    env = gym.make(FIGURE_EIGHT_ID, theta="pioneer3dx", dynamics="slow",
                   disturbance=[0.01, 0.0, 0.0, 0.1, 0.0])
    for seed in (0, 1, None):
        info = env.reset(seed=seed)[1]
        assert "plant" not in info  # a fixed plant is the configuration's
        plant = env.unwrapped.core.plant
        theta, accel, delta = plant.theta[0], plant.accel_limit[0], plant.disturbance[0]
        assert tuple(theta) == THETA_PRESETS["pioneer3dx"] == env.unwrapped.config["theta"]
        assert tuple(accel) == DYNAMICS_PRESETS["slow"]
        assert delta.tolist() == [0.01, 0.0, 0.0, 0.1, 0.0]
    venv = native(2)
    _, info = venv.reset(seed=0)
    assert "plant" not in info
    assert np.all(venv.unwrapped.core.plant.accel_limit == np.inf)  # "paper": no limit


def test_theta_choices_draw_presets_and_vectors_uniformly():
    vector = (0.8, 0.3, 0.1, 1.0, 0.1, 1.0)
    choices = ["paper", "khepera3", vector]
    expected = {THETA_PRESETS["paper"], THETA_PRESETS["khepera3"], vector}
    venv = native(64, theta_choices=choices)
    _, info = venv.reset(seed=0)
    drawn = [tuple(t) for t in info["plant"]["theta"]]
    assert set(drawn) == expected  # exact rows: no spread
    counts = [drawn.count(t) for t in expected]
    assert min(counts) >= 10  # uniform over three: about 21 each
    env = gym.make(FIGURE_EIGHT_ID, theta_choices=["wheelchair_55kg"])
    assert tuple(env.reset(seed=0)[1]["plant"]["theta"]) == THETA_PRESETS["wheelchair_55kg"]
    assert env.unwrapped.core.substeps > 1  # the stiff preset got its sub-steps


def test_theta_spread_scales_each_component_within_the_spread():
    spread = 0.25
    _, info = native(200, theta="pioneer3dx", theta_spread=spread).reset(seed=2)
    ratio = info["plant"]["theta"] / np.array(THETA_PRESETS["pioneer3dx"])
    assert np.all(np.abs(ratio - 1.0) <= spread)
    assert np.all(ratio.max(axis=0) > 1 + 0.8 * spread)
    assert np.all(ratio.min(axis=0) < 1 - 0.8 * spread)


def test_dynamics_choices_draw_the_presets_acceleration_limits():
    _, info = native(60, dynamics_choices=["slow", "very_slow", "paper"]).reset(seed=0)
    drawn = {tuple(row) for row in info["plant"]["accel_limit"]}
    assert drawn == {DYNAMICS_PRESETS["slow"], DYNAMICS_PRESETS["very_slow"],
                     (np.inf, np.inf)}


def test_the_drawn_acceleration_limit_binds():
    env = gym.make(FIGURE_EIGHT_ID, dynamics_choices=["very_slow"], dt=0.1).unwrapped
    env.reset(seed=0, options={"state": [0.0] * 5})
    state = env.step([1.0, 3.0])[4]["state"]
    u_dot_max, omega_dot_max = DYNAMICS_PRESETS["very_slow"]
    assert state[3] == pytest.approx(u_dot_max * 0.1, rel=1e-9)
    assert state[4] == pytest.approx(omega_dot_max * 0.1, rel=1e-9)


def test_disturbance_range_draws_delta_within_it_and_moves_the_robot():
    low, high = (np.array(v) for v in DISTURBANCE)
    _, info = native(100, disturbance_range=DISTURBANCE).reset(seed=0)
    delta = info["plant"]["disturbance"]
    assert np.all((low <= delta) & (delta <= high)) and np.all(delta[:, 2] == 0.0)
    assert np.all(delta.std(axis=0)[[0, 1, 3, 4]] > 0.2 * (high - low)[[0, 1, 3, 4]])
    # delta_x, delta_y of eq. 3 move a robot at rest under a zero command.
    env = gym.make(FIGURE_EIGHT_ID, disturbance_range=([0.1, -0.2, 0, 0, 0],
                                                      [0.1, -0.2, 0, 0, 0]))
    env.reset(seed=0, options={"state": [0.0] * 5})
    state = env.step([0.0, 0.0])[4]["state"]
    np.testing.assert_allclose(state[:2], [0.1 * 0.05, -0.2 * 0.05], rtol=1e-12)


# ------------------------------------------------------------ set_plant
NEW_PLANT = {"theta": THETA_PRESETS["wheelchair_125kg"], "accel_limit": (0.8, 2.0),
             "disturbance": (0.01, -0.02, 0.0, 0.05, -0.1)}


def reference_step(state, command, **plant):
    model = RobotModel(plant["theta"], a=0.1, accel_limit=plant.get("accel_limit"),
                       disturbance=plant.get("disturbance"))
    return model.step_array(np.asarray(state), np.asarray(command), 0.05)


@pytest.mark.parametrize("change", [{"theta": NEW_PLANT["theta"]}, NEW_PLANT],
                         ids=["theta", "theta, accel_limit, disturbance"])
def test_set_plant_mid_episode_changes_the_dynamics_from_the_next_step(change):
    command = np.array([0.7, -1.5])
    env = gym.make(FIGURE_EIGHT_ID).unwrapped
    _, info = env.reset(seed=0)
    for _ in range(10):
        before = info["state"]
        info = env.step(command)[4]
    np.testing.assert_allclose(info["state"], reference_step(before, command,
                                                             theta=THETA_PRESETS["paper"]),
                               rtol=1e-12, atol=1e-12)
    before = info["state"]
    assert "plant" not in info  # a fixed plant: the configuration says it
    env.core.set_plant(**change)
    info = env.step(command)[4]
    expected = reference_step(before, command, **change)
    np.testing.assert_allclose(info["state"], expected, rtol=1e-12, atol=1e-12)
    assert tuple(info["plant"]["theta"]) == change["theta"]
    # The vector env, for one robot of three: the others keep the nominal plant.
    venv = native(3)
    _, vinfo = venv.reset(seed=0)
    for _ in range(10):
        vinfo = venv.step(np.tile(command, (3, 1)))[4]
    before = vinfo["state"]
    venv.unwrapped.core.set_plant(**change, index=[1])
    vinfo = venv.step(np.tile(command, (3, 1)))[4]
    np.testing.assert_allclose(vinfo["state"][1], reference_step(before[1], command, **change),
                               rtol=1e-12, atol=1e-12)
    for i in (0, 2):
        np.testing.assert_allclose(vinfo["state"][i], reference_step(
            before[i], command, theta=THETA_PRESETS["paper"]), rtol=1e-12, atol=1e-12)
    assert tuple(vinfo["plant"]["theta"][1]) == change["theta"]
    assert tuple(vinfo["plant"]["theta"][0]) == THETA_PRESETS["paper"]


@pytest.mark.parametrize("index", [1, np.int64(1), [1], np.array([False, True, False]),
                                   slice(1, 2)], ids=repr)
def test_set_plant_takes_any_numpy_index_of_robots(index):
    # An int index used to raise after writing theta, leaving stale coefficients.
    venv = native(3)
    _, info = venv.reset(seed=0)
    venv.unwrapped.core.set_plant(**NEW_PLANT, index=index)
    command = np.array([0.7, -1.5])
    after = venv.step(np.tile(command, (3, 1)))[4]
    np.testing.assert_allclose(after["state"][1], reference_step(info["state"][1], command,
                                                                 **NEW_PLANT),
                               rtol=1e-12, atol=1e-12)
    assert tuple(after["plant"]["theta"][1]) == NEW_PLANT["theta"]
    assert tuple(after["plant"]["theta"][0]) == tuple(after["plant"]["theta"][2]) \
        == THETA_PRESETS["paper"]


def test_set_plant_refuses_bad_values_and_writes_nothing():
    core = native(2).unwrapped.core
    before = core.plant.coefficients.copy()
    for bad, match in [({"theta": (1.0, 0.4, 0.2, -1.0, 0.2, 0.9)}, "theta4"),
                       ({"theta": (1.0, 0.4, 0.2)}, "theta"),
                       ({"theta": THETA_PRESETS["paper"], "accel_limit": (0.0, 1.0)}, "accel_limit"),
                       ({"disturbance": (0, 0, 0.1, 0, 0)}, "disturbance")]:
        with pytest.raises(ValueError, match=match):
            core.set_plant(**bad)
        np.testing.assert_array_equal(core.plant.coefficients, before)


# ---------------------------------------------- compiled batch == rk4 on floats
def stiff_plant(n, dt, seed=0):
    rng = np.random.default_rng(seed)
    names = ["paper", "wheelchair_55kg", "khepera3", "pioneer2", "wheelchair_125kg"]
    theta = np.array([THETA_PRESETS[names[i % len(names)]] for i in range(n)])
    theta = theta * (1.0 + rng.uniform(-0.3, 0.3, theta.shape))
    limit = np.where(rng.random((n, 2)) < 0.5, np.inf, rng.uniform(0.2, 4.0, (n, 2)))
    delta = rng.normal(0.0, 0.05, (n, 5))
    delta[:, 2] = 0.0
    plant = Plant(n, dt, 0.1)
    plant.set(theta=theta, accel_limit=limit, disturbance=delta)
    return plant


@pytest.mark.parametrize("dt", [0.02, 0.05, 0.2])
def test_the_compiled_integrator_gives_the_bits_of_rk4_on_floats(dt):
    # The batch inlines the scalar rk4 (register_jitable): robot by robot, the same
    # float64 numbers as the function called on Python floats (the single env's path).
    n = 40
    plant = stiff_plant(n, dt, seed=int(dt * 100))
    assert len(np.unique(plant.substeps)) >= 3  # robots with different sub-step counts
    rng = np.random.default_rng(1)
    state = np.concatenate([rng.normal(0, 1, (3, n)), rng.normal(0, 0.5, (2, n))])
    compiled = make_integrator("numba")
    assert compiled.name == "numba" and make_integrator("auto").name == "numba"
    a = np.concatenate([state, np.cos(state[2:3]), np.sin(state[2:3])])
    floats = [tuple(a[:7, i].tolist()) for i in range(n)]
    for _ in range(50):
        command = rng.uniform(-1, 1, (2, n)) * [[1.0], [3.0]]
        # rows: the state (0-4), cos psi and sin psi (5, 6), the divergence flag (7)
        a = compiled.step(np.ascontiguousarray(a[:5]), np.ascontiguousarray(a[5:7]), command,
                          plant)
        assert a.shape == (STEP_ROWS, n)
        for i in range(n):
            args = (*plant.coefficients[:, i].tolist(), plant.a, float(plant.substep_s[i]),
                    int(plant.substeps[i]))
            new = rk4(*floats[i], *command[:, i].tolist(), *args)
            floats[i] = (*new, math.cos(new[2]), math.sin(new[2]))
            assert floats[i] == tuple(a[:7, i].tolist())
    assert np.all(np.isfinite(a)) and not a[7].any()


def test_the_numpy_integrator_is_refused_with_the_reason():
    for name in ("numpy", "fast", 3):
        with pytest.raises(ValueError, match="integrator must be one of") as caught:
            make_integrator(name)
        assert repr(name) in str(caught.value) and "'auto', 'numba'" in str(caught.value)
    with pytest.raises(ValueError, match="numba is a required dependency"):
        native(2, integrator="numpy")


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
def test_robots_past_the_reference_table_give_the_tabulated_numbers(mode):
    # Past the tabulated reference the compiled step reads rows evaluated for those
    # steps (ReferenceTable.rows): the same numbers as reading the table, with
    # next-step resets inside the call too, and the table is never extended past.
    kwargs = {**SHORT, **RANDOMISED, "theta_spread": 0.3}
    envs = [native(6, mode, **kwargs) for _ in range(2)]
    table = envs[1].unwrapped.core.reference_table
    table.max_steps, table.table = 7, table.table[:7]
    assert [e.unwrapped.integrator for e in envs] == ["numba", "numba"]
    outs = [e.reset(seed=5) for e in envs]
    assert np.array_equal(outs[0][0], outs[1][0])
    for a in actions(6, 80, seed=2):
        (o1, r1, t1, u1, i1), (o2, r2, t2, u2, i2) = (e.step(a) for e in envs)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
        assert np.array_equal(t1, t2) and np.array_equal(u1, u2)
        assert np.array_equal(i1["state"], i2["state"])
        assert_same_plant(plant_of(i1), plant_of(i2))
    assert len(table.table) == 7


def test_the_integrator_writes_no_file(tmp_path):
    home, cache, tmp, work = (tmp_path / d for d in ("home", "cache", "tmp", "work"))
    for d in (home, cache, tmp, work):
        d.mkdir()
    code = textwrap.dedent("""
        import gymnasium as gym, numpy as np, rowbot_env
        venv = gym.make_vec("RowBot/FigureEight-v0", num_envs=8, integrator="numba",
                            vectorization_mode="vector_entry_point",
                            theta_choices=["paper", "khepera3"], theta_spread=0.3)
        assert venv.unwrapped.integrator == "numba"
        for seed in range(3):
            venv.reset(seed=seed)
            for _ in range(5):
                venv.step(np.zeros((8, 2)))
        print("ran")
    """)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(HOME=str(home), XDG_CACHE_HOME=str(cache), TMPDIR=str(tmp),
               PYTHONDONTWRITEBYTECODE="1", PYTHONPATH=str(ROOT))
    package = sorted(str(p) for p in (ROOT / "rowbot_env").rglob("*"))  # e.g. a Numba cache
    out = subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.split() == ["ran"], out.stderr
    written = [str(p) for p in tmp_path.rglob("*") if p.is_file()]
    assert written == []
    assert sorted(str(p) for p in (ROOT / "rowbot_env").rglob("*")) == package


# --------------------------------------------------------- bad keywords
@pytest.mark.parametrize("kwargs, match", [
    ({"theta_choices": "paper"}, "theta_choices"),
    ({"theta_choices": []}, "theta_choices"),
    ({"theta_choices": ["nope"]}, r"theta_choices\[0\]"),
    ({"theta_choices": ["paper", (1.0, 0.4)]}, r"theta_choices\[1\]"),
    ({"theta_choices": [(1.0, -0.4, 0.2, 1.1, 0.2, 0.9)]}, r"theta_choices\[0\]"),
    ({"theta_spread": -0.1}, "theta_spread"),
    ({"theta_spread": 0.95}, "theta_spread"),
    ({"theta_spread": "0.1"}, "theta_spread"),
    ({"theta_spread": True}, "theta_spread"),
    ({"theta_spread": float("nan")}, "theta_spread"),
    ({"theta": (0.001, 0.4, 0.0, 1.0, 0.0, 1.0), "theta_spread": 0.9}, "theta_spread=0.9"),
    ({"theta_choices": ["paper", (1e-6, 0.4, 0.0, 1.0, 0.0, 1.0)]}, "theta_choices="),
    ({"dynamics_choices": "slow"}, "dynamics_choices"),
    ({"dynamics_choices": []}, "dynamics_choices"),
    ({"dynamics_choices": ["slow", "warp"]}, r"dynamics_choices\[1\]"),
    ({"dynamics_choices": [None]}, r"dynamics_choices\[0\]"),
    ({"disturbance_range": (0.0, 1.0)}, "disturbance_range"),
    ({"disturbance_range": ([0] * 5,)}, "disturbance_range"),
    ({"disturbance_range": ([0.1, 0, 0, 0, 0], [0.0, 0, 0, 0, 0])}, "disturbance_range"),
    ({"disturbance_range": ([0, 0, -1, 0, 0], [0, 0, 1, 0, 0])}, "disturbance_range"),
    ({"disturbance_range": ([0] * 5, [np.inf] * 5)}, "disturbance_range"),
    ({"disturbance_range": ([0] * 4, [0] * 4)}, "disturbance_range"),
    ({"disturbance_range": "wind"}, "disturbance_range"),
], ids=repr)
def test_bad_randomisation_keywords_name_the_keyword(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(FIGURE_EIGHT_ID, **kwargs)
    with pytest.raises(ValueError, match=match):
        native(2, **kwargs)
