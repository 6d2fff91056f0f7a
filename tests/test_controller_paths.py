"""The two paths of ``BaselineController.predict`` give the same numbers: one env on plain
Python floats (``act_one``), a batch on NumPy columns (``act``).

Both paths evaluate the same formula text (``rowbot_baselines.base.Num``: a float or a
column), so they agree bit for bit on every machine; the tests below compare them with
``assert_array_equal``, never with a tolerance. The estimator's sums over ``Phi^T`` are
also compared with the einsum formulation they replace (the numbers before this change):
equal bit for bit on x86-64 with AVX2, where the explicit sums follow einsum's order; the
tolerance of that one test (1e-12 relative) covers a NumPy build or CPU whose einsum sums
in another order.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rowbot_baselines
from rowbot_baselines.base import episode_start_one, single_row
from rowbot_env import FIGURE_EIGHT_ID, ROW_CROP_ID
from rowbot_env.identification.regressor_form import filtered_regressor

PATHS = ["kinematic", "dynamic", "adaptive_dynamic", "mrac", "pure_pursuit", "stanley", "lqr"]
"""Every baseline without a solver: the first four have a float path of their own, the
others run ``act`` on a batch of one through the default ``act_one``."""


def internals(controller) -> list[np.ndarray]:
    """The memory a controller exposes (theta_hat, MRAC gains and reference model)."""
    if controller.name == "adaptive_dynamic":
        return [controller.theta_hat]
    if controller.name == "mrac":
        return [controller.k_u, controller.l_u, controller.k_omega, controller.l_omega,
                controller.model_velocity]
    return []


def run_both(name: str, env_id: str, seeds: list[int], steps: int, restart: int | None,
             **env_kwargs) -> None:
    """Drive ``len(seeds)`` envs with one batch controller, and the same envs' copies
    with one controller each (the one-env path); restart env 0 at step ``restart``
    (``None``: never)."""
    batch_envs = [gym.make(env_id, **env_kwargs) for _ in seeds]
    single_envs = [gym.make(env_id, **env_kwargs) for _ in seeds]
    batch = rowbot_baselines.make(name, batch_envs[0])
    singles = [rowbot_baselines.make(name, e) for e in single_envs]
    obs_b = np.stack([e.reset(seed=s)[0] for e, s in zip(batch_envs, seeds)])
    obs_s = [e.reset(seed=s)[0] for e, s in zip(single_envs, seeds)]
    starts = np.ones(len(seeds), dtype=bool)
    for k in range(steps):
        if k == restart:
            starts[0] = True
            obs_b[0] = batch_envs[0].reset(seed=100)[0]
            obs_s[0] = single_envs[0].reset(seed=100)[0]
        actions, _ = batch.predict(obs_b, episode_start=starts)
        one = [c.predict(o, episode_start=bool(st))[0]
               for c, o, st in zip(singles, obs_s, starts)]
        np.testing.assert_array_equal(actions, np.stack(one), err_msg=f"{name} step {k}")
        for i, c in enumerate(singles):
            for got, want in zip(internals(c), internals(batch)):
                np.testing.assert_array_equal(got[0], want[i], err_msg=f"{name} step {k}")
        starts[:] = False
        for i in range(len(seeds)):
            obs_b[i], _, term, trunc, _ = batch_envs[i].step(actions[i])
            obs_s[i], *_ = single_envs[i].step(one[i])
            assert not (term or trunc)


@pytest.mark.parametrize("name", PATHS)
def test_one_env_path_equals_the_batch_path_on_the_figure_eight(name):
    # the LQR tracker iterates its Riccati recursion longer for the whole batch when any
    # env starts an episode (rowbot_baselines.lqr_tracker), so its batch equals its
    # single envs only without a restart of one env
    run_both(name, FIGURE_EIGHT_ID, [0, 1, 2], steps=250,
             restart=None if name == "lqr" else 120, dynamics="fast",
             start_position_std=0.2, start_heading_std=0.5)


@pytest.mark.parametrize("name", ["kinematic", "adaptive_dynamic", "mrac", "pure_pursuit"])
def test_one_env_path_equals_the_batch_path_on_the_row_crop(name):
    run_both(name, ROW_CROP_ID, [0, 3], steps=200, restart=90)


def einsum_estimator_step(estimator, filters, previous, now, command, theta):
    """The estimator's update as written before the float path (eqs. 27-34 with
    ``np.einsum``), for a batch without episode starts."""
    held = np.concatenate([command, 0.5 * (previous + now)], axis=-1)
    filters = estimator._decay * filters + estimator._input_gain * held
    phi_t = filtered_regressor(now, filters[:, 2:], estimator.lam)
    error = filters[:, 0:2] - np.einsum("nij,nj->ni", phi_t, theta)
    eps = error / (1.0 + np.einsum("nij,nij->ni", phi_t, phi_t))
    step = estimator.context.dt * estimator.gamma * np.einsum("nij,ni->nj", phi_t, eps)
    theta = theta + step
    theta[:, :2] = np.maximum(theta[:, :2], estimator.theta_min)
    return filters, theta


def test_the_estimator_gives_the_numbers_of_the_einsum_formulation():
    env = gym.make(FIGURE_EIGHT_ID, dynamics="slow", start_position_std=0.2,
                   start_heading_std=0.5)
    estimator = rowbot_baselines.ParameterEstimator(env, gamma=(5, 4, 3, 2, 1, 0.5))
    rng = np.random.default_rng(0)
    n = 64
    filters = rng.normal(size=(n, 6)) * 10.0 ** rng.uniform(-3, 1, size=(n, 6))
    theta = np.abs(rng.normal(size=(n, 6))) + 0.05
    previous = rng.normal(size=(n, 4))
    for _ in range(50):
        u, omega = rng.normal(size=(2, n))
        now = np.stack([u, omega, -omega * omega, u * omega], axis=-1)
        command = rng.normal(size=(n, 2))
        want_f, want_theta = einsum_estimator_step(estimator, filters, previous, now,
                                                   command, theta)
        got_f, got_theta = estimator._step(list(filters.T), list(previous.T), list(now.T),
                                           list(command.T), list(theta.T))
        got_theta[0] = np.maximum(got_theta[0], estimator.theta_min[0])
        got_theta[1] = np.maximum(got_theta[1], estimator.theta_min[1])
        np.testing.assert_array_equal(np.stack(got_f, axis=-1), want_f)  # no sums: exact
        np.testing.assert_allclose(np.stack(got_theta, axis=-1), want_theta, rtol=1e-12,
                                   atol=0.0)
        # the float path, env by env, is the column path bit for bit
        for i in range(0, n, 7):
            one_f, one_theta = estimator._step(filters[i].tolist(), previous[i].tolist(),
                                               now[i].tolist(), command[i].tolist(),
                                               theta[i].tolist())
            np.testing.assert_array_equal(one_f, np.stack(got_f, axis=-1)[i])
            np.testing.assert_array_equal(one_theta[2:], np.stack(got_theta, axis=-1)[i, 2:])
        filters, theta, previous = want_f, want_theta, now


def test_inputs_the_one_env_path_leaves_to_the_batch_path_give_the_same_numbers():
    env = gym.make(FIGURE_EIGHT_ID)
    obs, _ = env.reset(seed=4)
    obs, *_ = env.step(np.array([0.2, 0.3], dtype=np.float32))
    size = obs.size
    assert single_row(obs, size) == np.asarray(obs, dtype=np.float64).tolist()
    for other in (obs.tolist(), obs.astype(np.float16), obs[None].astype(np.int64), obs[:-1],
                  np.full(size, np.nan), np.full(size, 1e308), obs[None, None]):
        assert single_row(other, size) is None
    assert single_row(obs[None], size) is not None
    outputs = []
    for given in (obs, obs[None], obs.tolist(), obs.astype(np.float64), [obs.tolist()]):
        controller = rowbot_baselines.make("adaptive_dynamic", env)
        controller.predict(given, episode_start=True)
        action, _ = controller.predict(given, episode_start=[False])
        outputs.append(np.asarray(action).reshape(2))
        assert np.shape(action) == np.shape(given)[:-1] + (2,)
    for other in outputs[1:]:
        np.testing.assert_array_equal(other, outputs[0])


@pytest.mark.parametrize("given, want", [(None, False), (True, True), (np.bool_(False), False),
                                         ([True], True), (np.array([1]), True),
                                         (np.array([[False]]), False), (0, False)])
def test_episode_start_of_one_env(given, want):
    assert episode_start_one(given) is want


def test_episode_start_of_one_env_refuses_several():
    with pytest.raises(ValueError, match="episode_start must be None, a bool or 1 bools"):
        episode_start_one([True, False])


@pytest.mark.parametrize("name", ["kinematic", "dynamic", "adaptive_dynamic", "mrac"])
def test_one_env_path_refuses_a_non_finite_command_and_keeps_working(name):
    env = gym.make(FIGURE_EIGHT_ID)
    obs, _ = env.reset(seed=0)
    controller = rowbot_baselines.make(name, env)
    with pytest.raises(ValueError, match="non-finite command .* for env 0"):
        controller.predict(np.full(obs.shape, 1e200), episode_start=True)
    with pytest.raises(ValueError, match="observation must be finite"):
        controller.predict(np.full(obs.shape, np.inf))
    # a sum that overflows is no refusal: the exact check decides, the command is refused
    with pytest.raises(ValueError, match="non-finite command"):
        controller.predict(np.full(obs.shape, 1e308), episode_start=True)
    fresh = rowbot_baselines.make(name, env)
    want, _ = fresh.predict(obs, episode_start=True)
    got, _ = controller.predict(obs, episode_start=True)
    np.testing.assert_array_equal(got, want)
