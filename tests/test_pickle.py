"""Issue 9, item 3: environments pickle, copy and cross process boundaries.

Every registered id, single and native vector (both autoreset modes), bare and in
Gymnasium's common wrappers, survives ``pickle``, ``copy.deepcopy`` and ``cloudpickle``
mid-episode, and the copy continues bit for bit with the original (its generators,
plants, reference table and wrapper statistics travel with it)."""

from __future__ import annotations

import copy
import pickle

import cloudpickle
import gymnasium as gym
import gymnasium.wrappers as W
import gymnasium.wrappers.vector as VW
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from rowbot_env import ENV_SPECS

IDS = sorted(ENV_SPECS)
# Short episodes with randomised plants: the copies cross resets and plant draws.
CONFIG = {"max_error": 0.3, "episode_steps": 25, "theta_spread": 0.2,
          "dynamics_choices": ["paper", "slow"]}

COPIES = {
    "pickle": lambda env: pickle.loads(pickle.dumps(env)),
    "deepcopy": copy.deepcopy,
    "cloudpickle": lambda env: cloudpickle.loads(cloudpickle.dumps(env)),
}
SINGLE_WRAPPERS = {
    "bare": lambda env: env,
    "RecordEpisodeStatistics": W.RecordEpisodeStatistics,
    "NormalizeObservation": W.NormalizeObservation,
    "FrameStackObservation": lambda env: W.FrameStackObservation(env, 3),
    "ClipAction": W.ClipAction,
    "TimeLimit": lambda env: W.TimeLimit(env, 18),
    "RescaleAction": lambda env: W.RescaleAction(env, -1.0, 1.0),
    "all": lambda env: W.TimeLimit(W.ClipAction(W.FrameStackObservation(
        W.NormalizeObservation(W.RecordEpisodeStatistics(env)), 2)), 18),
}
VECTOR_WRAPPERS = {
    "bare": lambda env: env,
    "RecordEpisodeStatistics": VW.RecordEpisodeStatistics,
    "NormalizeObservation": VW.NormalizeObservation,
    "ClipAction": VW.ClipAction,
    "RescaleAction": lambda env: VW.RescaleAction(env, -1.0, 1.0),
    "all": lambda env: VW.ClipAction(VW.NormalizeObservation(VW.RecordEpisodeStatistics(env))),
    "RecordEpisodeStatistics+ClipAction": lambda env: VW.ClipAction(
        VW.RecordEpisodeStatistics(env)),
}
# Gymnasium's vector NormalizeObservation refuses a SAME_STEP env (by design).
NEXT_STEP_ONLY = {"NormalizeObservation", "all"}
# Gymnasium's ClipAction and RescaleAction hold closures (Gymnasium 1.x), which the
# standard pickle refused; rowbot_env.envs.wrapper_pickling rebuilds them from their arguments.


def cases(wrappers, modes=(None,)):
    return [pytest.param(env_id, w, c, *([m] if m else []),
                         id="-".join([env_id, w, c, *([m.value] if m else [])]))
            for env_id in IDS for w in wrappers for c in COPIES for m in modes
            if not (m is AutoresetMode.SAME_STEP and w in NEXT_STEP_ONLY)]


def assert_same(a, b):
    """Observations, rewards, flags and infos equal bit for bit."""
    assert type(a) is type(b)
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            if not (key in ("t", "_t") and "r" in a and "l" in a):  # episode wall time
                assert_same(a[key], b[key])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    elif isinstance(a, np.ndarray) and a.dtype == object:
        for x, y in zip(a, b):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    else:
        assert a == b or (a != a and b != b)


def action_sequence(shape, steps, seed):
    rng = np.random.default_rng(seed)
    scale = np.array([1.3, 3.5])  # a little past the box: ClipAction and saturation work
    return [(rng.uniform(-1, 1, shape) * scale).astype(np.float32) for _ in range(steps)]


def run_single(env, actions):
    out = []
    for a in actions:
        result = env.step(a)
        out.append(result)
        if result[2] or result[3]:
            out.append(env.reset())  # unseeded: continues the copied generator
    return out


@pytest.mark.parametrize("env_id, wrapper, how", cases(SINGLE_WRAPPERS))
def test_single_env_copies_continue_bit_for_bit(env_id, wrapper, how):
    env = SINGLE_WRAPPERS[wrapper](gym.make(env_id, **CONFIG))
    env.reset(seed=3)
    run_single(env, action_sequence(2, 7, seed=0))  # mid-episode
    twin = COPIES[how](env)
    assert twin is not env and twin.unwrapped is not env.unwrapped
    actions = action_sequence(2, 45, seed=1)
    first, second = run_single(env, actions), run_single(twin, actions)
    assert_same(first, second)
    assert sum(len(r) == 2 for r in first) >= 1  # the copies went through a reset


@pytest.mark.parametrize("env_id, wrapper, how, mode", cases(
    VECTOR_WRAPPERS, (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)))
def test_native_vector_env_copies_continue_bit_for_bit(env_id, wrapper, how, mode):
    n = 3
    venv = VECTOR_WRAPPERS[wrapper](gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode,
        **CONFIG))
    venv.reset(seed=3)
    for a in action_sequence((n, 2), 7, seed=0):
        venv.step(a)
    twin = COPIES[how](venv)
    assert twin.unwrapped is not venv.unwrapped
    assert twin.unwrapped.integrator == venv.unwrapped.integrator
    ended = 0
    for a in action_sequence((n, 2), 40, seed=1):
        first, second = venv.step(a), twin.step(a)
        assert_same(first, second)
        ended += int(np.sum(first[2] | first[3]))
    assert ended >= n  # the copies went through autoresets
    assert_same(venv.reset(), twin.reset())


def test_a_copy_is_independent_of_its_original():
    env = gym.make(IDS[0], **CONFIG).unwrapped
    env.reset(seed=0)
    twin = copy.deepcopy(env)
    theta = env.core.plant.theta.copy()
    env.core.set_plant(theta=(0.5, 0.2, 0.0, 1.0, 0.0, 1.0))
    for _ in range(3):
        env.step([1.0, 1.0])
    np.testing.assert_array_equal(twin.core.plant.theta, theta)
    assert twin.core.steps == 0 and env.core.steps == 3


@pytest.mark.parametrize("how", sorted(COPIES))
def test_a_copied_plant_stays_read_only(how):
    # An in-place write would bypass Plant.set and leave the coefficients stale.
    venv = gym.make_vec(IDS[0], num_envs=2, vectorization_mode="vector_entry_point")
    plant = COPIES[how](venv).unwrapped.core.plant
    for array in (plant.theta, plant.accel_limit, plant.disturbance):
        with pytest.raises(ValueError, match="read-only"):
            array[0, 0] = 5.0
    plant.set(theta=(0.5, 0.2, 0.0, 1.0, 0.0, 1.0), index=[0])  # the way to change it
    assert plant.coefficients[4, 0] == 2.0  # 1 / theta1


def test_sb3_subproc_vec_env_with_spawn_runs_the_id_with_its_module():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    env_id = "rowbot_env:RowBot/FigureEight-v0"
    venv = SubprocVecEnv([lambda: gym.make(env_id, max_error=0.5) for _ in range(2)],
                         start_method="spawn")
    try:
        venv.seed(0)
        obs = venv.reset()
        assert obs.shape == (2, 22) and np.all(np.isfinite(obs))
        for _ in range(5):
            obs, reward, done, infos = venv.step(np.array([[0.3, 0.1], [0.2, -0.1]]))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        assert [info["diverged"] for info in infos] == [False, False]
    finally:
        venv.close()


def test_sb3_subproc_vec_env_with_spawn_runs_the_plain_id_from_a_script(tmp_path):
    # A spawned worker re-imports the main script, so a script that imports rowbot_env
    # at its top registers the ids there too: the plain id works (docs/environments.md says so).
    import subprocess
    import sys

    script = tmp_path / "train_script.py"
    script.write_text(
        "import numpy as np\n"
        "import rowbot_env  # registers RowBot/... in every spawned worker too\n"
        "from stable_baselines3.common.env_util import make_vec_env\n"
        "from stable_baselines3.common.vec_env import SubprocVecEnv\n"
        "if __name__ == '__main__':\n"
        "    venv = make_vec_env('RowBot/FigureEight-v0', 2, seed=0, vec_env_cls=SubprocVecEnv,\n"
        "                        vec_env_kwargs={'start_method': 'spawn'})\n"
        "    obs = venv.reset()\n"
        "    obs, *_ = venv.step(np.zeros((2, 2)))\n"
        "    print('shape', obs.shape, bool(np.isfinite(obs).all()))\n"
        "    venv.close()\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "shape (2, 22) True" in out.stdout
