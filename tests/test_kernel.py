"""The compiled batch integrator (rowbot_env._kernel): generated from the model's own
formulas, the same float64 numbers as the Python-float path, a clear fallback."""

from __future__ import annotations

import os
import shutil

import gymnasium as gym
import numpy as np
import pytest

from rowbot_env import FIGURE_EIGHT_ID, _kernel, core
from rowbot_env._kernel import KernelUnavailable, compile_integrator, integrator_source
from rowbot_env._ops import NUMPY, SCALAR
from rowbot_env.model import THETA_PRESETS, RobotModel

needs_cc = pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None,
                              reason="no C compiler (cc): the kernel cannot be built here")

MODELS = [
    pytest.param(RobotModel(THETA_PRESETS["paper"]), id="paper"),
    pytest.param(RobotModel(THETA_PRESETS["paper"], accel_limit=(0.3, 1.745)), id="saturated"),
    pytest.param(RobotModel(THETA_PRESETS["khepera3"], a=0.05,
                            disturbance=(0.01, -0.02, 0.0, 0.1, -0.3)), id="stiff-disturbed"),
]


def batch(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    state = np.vstack([rng.normal(0, 2, (2, n)), rng.uniform(-7, 7, n),
                       rng.uniform(-1, 1, n), rng.uniform(-4, 4, n)])
    command = np.vstack([rng.uniform(-1, 1, n), rng.uniform(-3, 3, n)])
    heading = np.vstack([np.cos(state[2]), np.sin(state[2])])
    return state, command, heading


@needs_cc
@pytest.mark.parametrize("model", MODELS)
def test_kernel_gives_the_python_float_numbers_bit_for_bit(model):
    dt = 0.05
    n_sub = model.substeps(dt)
    h = dt / n_sub
    kernel = compile_integrator(model, h, n_sub)
    state, command, heading = batch(257)
    out = kernel(state, command, heading)
    scalar = model._compiled(SCALAR)[1]
    for i in range(state.shape[1]):
        expected = scalar(tuple(state[:, i].tolist()), tuple(command[:, i].tolist()), h, n_sub,
                          tuple(heading[:, i].tolist()))
        assert out[:, i].tolist() == list(expected), i
    numpy = np.array(model._compiled(NUMPY)[1](tuple(state), tuple(command), h, n_sub,
                                                tuple(heading)))
    if n_sub == 1:  # no sine inside the step: NumPy's path is the same numbers too
        np.testing.assert_array_equal(out, numpy)
    else:  # NumPy's and the C library's sines may differ in the last bit
        np.testing.assert_allclose(out, numpy, rtol=0, atol=1e-12)


def test_kernel_follows_the_model():
    a = integrator_source(RobotModel(THETA_PRESETS["paper"]), 0.05, 1)
    assert a == integrator_source(RobotModel(THETA_PRESETS["paper"]), 0.05, 1)
    assert a != integrator_source(RobotModel(THETA_PRESETS["pioneer3dx"]), 0.05, 1)
    assert "sin(" not in a  # one sub-step: no sine (the heading comes in)
    two = integrator_source(RobotModel(THETA_PRESETS["paper"]), 0.025, 2)
    many = integrator_source(RobotModel(THETA_PRESETS["paper"]), 0.025 / 100, 200)
    assert "sin(" in two and "k < 2;" in two and "k < 200;" in many
    assert len(many.splitlines()) == len(two.splitlines())  # a C loop, not unrolled


@needs_cc
def test_compiled_and_numpy_vector_envs_agree_over_episodes():
    kwargs = {"num_envs": 16, "vectorization_mode": "vector_entry_point",
              "max_episode_steps": 60, "max_error": 0.4, "dynamics": "slow"}
    compiled = gym.make_vec(FIGURE_EIGHT_ID, kernel="c", **kwargs)
    numpy = gym.make_vec(FIGURE_EIGHT_ID, kernel="numpy", **kwargs)
    assert (compiled.unwrapped.kernel, numpy.unwrapped.kernel) == ("c", "numpy")
    compiled.reset(seed=3)
    numpy.reset(seed=3)
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(150):
        actions = rng.uniform(-1, 1, (16, 2)) * [0.6, 3.0]
        a, b = compiled.step(actions), numpy.step(actions)
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a[4]["state"], b[4]["state"])
        resets += int((a[2] | a[3]).sum())
    assert resets > 0


def test_without_a_compiler_auto_falls_back_with_a_warning_and_c_raises(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "no-such-compiler-rowbot")
    monkeypatch.setenv("ROWBOT_ENV_CACHE", str(tmp_path))
    monkeypatch.setattr(_kernel, "_LOADED", {})
    monkeypatch.setattr(core, "_WARNED", set())
    with pytest.warns(RuntimeWarning, match="runs on NumPy.*no C compiler"):
        venv = gym.make_vec(FIGURE_EIGHT_ID, num_envs=2)
    assert venv.unwrapped.kernel == "numpy"
    venv.reset(seed=0)
    venv.step(np.zeros((2, 2)))
    with pytest.raises(KernelUnavailable, match="no-such-compiler-rowbot"):
        gym.make_vec(FIGURE_EIGHT_ID, num_envs=2, kernel="c")


@needs_cc
def test_a_damaged_cache_file_is_rebuilt(monkeypatch, tmp_path):
    monkeypatch.setenv("ROWBOT_ENV_CACHE", str(tmp_path))
    monkeypatch.setattr(_kernel, "_LOADED", {})
    model = RobotModel((1.0, 0.4, 0.2, 1.1, 0.2, 0.9137))  # loaded nowhere yet
    library = _kernel.library_path(integrator_source(model, 0.05, 1))
    library.write_bytes(b"not a shared library")  # e.g. a disk that filled up
    kernel = compile_integrator(model, 0.05, 1)
    assert kernel.library == library and library.read_bytes()[:4] == b"\x7fELF"  # rebuilt
    state, command, heading = batch(4)
    np.testing.assert_array_equal(kernel(state, command, heading),
                                  np.array(model._compiled(NUMPY)[1](
                                      tuple(state), tuple(command), 0.05, 1, tuple(heading))))


def test_bad_kernel_is_rejected():
    with pytest.raises(ValueError, match=r"kernel must be one of \['auto', 'c', 'numpy'\]"):
        gym.make_vec(FIGURE_EIGHT_ID, num_envs=2, kernel="fortran")


@needs_cc
def test_the_kernel_checks_its_blocks():
    model = RobotModel(THETA_PRESETS["paper"])
    kernel = compile_integrator(model, 0.05, 1)
    state, command, heading = batch(8)
    with pytest.raises(ValueError, match="command must be a C-contiguous float64"):
        kernel(state, np.asfortranarray(command.T).T[:, ::2], heading)
    with pytest.raises(ValueError, match=r"state must be .*\(5, 8\)"):
        kernel(state[:4], command, heading)
