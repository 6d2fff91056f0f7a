"""Issue 18: the QPs of the adaptive NMPC's start transient that ``qrqp`` gives up on
(docs/comparison.md, "The QP's iteration cap"). They are feasible and qpOASES solves
them, so ``qrqp`` cycles; ``qp_fallback`` (off by default) solves such a period again on
qpOASES, and changes nothing where ``qrqp`` succeeds."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import rowbot_baselines  # noqa: E402
from rowbot_agents.evaluation import run_episode  # noqa: E402


def test_the_qps_qrqp_gives_up_on_are_feasible_and_qpoases_solves_them():
    """The experiment of ``nmpc_iterations --qp-check`` on fast seed 8's first 10
    periods (the default: no fallback): the replayed SQP is the
    controller's (its last iterate equal to sqpmethod's), HiGHS's phase-1 LP finds every
    QP feasible, ``qrqp`` fails on many of them (measured 21 of 30, 20 at its cap) and
    qpOASES solves all of them, to a lower objective (measured up to 0.395 lower)."""
    from rowbot_scripts.nmpc_iterations import Case, qp_check

    result = qp_check(Case("default", "figure_eight", "fast", 8, 0.5, "adaptive_nmpc"))
    qps = result["qps"]
    assert result["periods"] == 10 and result["fallbacks"] == 0
    assert result["replay_error"] < 1e-9  # measured 0
    assert all(q["phase1_solved"] and q["phase1"] < 1e-9 for q in qps)
    failed = [q for q in qps if not q["qrqp_success"]]
    assert len(failed) >= 10 and sum(q["qrqp_at_cap"] for q in failed) >= 10
    assert all(q["qpoases_success"] for q in qps)
    assert max(q["objective_gap"] for q in failed) > 1e-3  # qrqp's point is not optimal
    assert min(q["objective_gap"] for q in qps) > -1e-6  # qpOASES never worse


def test_the_adaptive_nmpc_solves_the_failed_periods_again_on_qpoases():
    """qpOASES behind ``qrqp`` (``qp_fallback="qpoases"``) against the default (none) on
    fast seed 8's first 0.5 s: the periods whose QP ``qrqp`` failed are solved again
    (measured 4 of 10), their statistics say so, and the solutions are the old ones until
    the first of them."""
    records, policies = {}, {}
    for label, gains in (("fallback", {"qp_fallback": "qpoases"}), ("none", {})):
        def factory(env, gains=gains, label=label):
            policies[label] = rowbot_baselines.make("adaptive_nmpc", env, **gains)
            return policies[label]
        records[label] = run_episode(
            factory, seed=8, dynamics="fast", duration=0.5,
            recorders={"fallback": lambda p: p.last_stats["qp_fallback"],
                       "plan": lambda p: np.array(p.memory["w"][0])})
    assert policies["fallback"].qp_fallback == "qpoases" and policies["none"].qp_fallback is None
    used = records["fallback"].internals["fallback"]
    assert policies["fallback"].fallbacks == used.sum() >= 2
    assert records["none"].internals["fallback"].sum() == 0
    # the solutions (states and commands over the horizon) equal up to the first period
    # solved again, then not
    first = int(np.argmax(used))
    plans = [records[k].internals["plan"] for k in ("fallback", "none")]
    np.testing.assert_array_equal(plans[0][:first], plans[1][:first])
    assert np.max(np.abs(plans[0][first] - plans[1][first])) > 1e-3
    assert not records["fallback"].terminated


def test_the_known_model_nmpc_is_unchanged_where_qrqp_solves():
    runs = {}
    for label, gains in (("fallback", {"qp_fallback": "qpoases"}), ("none", {})):
        pol = {}

        def factory(env, gains=gains, pol=pol):
            pol["p"] = rowbot_baselines.make("nmpc", env, **gains)
            return pol["p"]
        runs[label] = (run_episode(factory, seed=0, dynamics="slow", duration=5.0), pol["p"])
    assert runs["fallback"][1].fallbacks == 0
    np.testing.assert_array_equal(runs["fallback"][0].command, runs["none"][0].command)


def test_the_fallback_is_checked():
    env = gym.make("RowBot/FigureEight-v0")
    for gains in ({"qp_fallback": "hpipm"}, {"qp_fallback": "qrqp"},
                  {"qp_fallback": "osqp", "solver": "ipopt"}):
        with pytest.raises(ValueError, match="qp_fallback must be None or one of"):
            rowbot_baselines.make("nmpc", env, **gains)
    assert rowbot_baselines.make("nmpc", env).fallback_solver is None
    assert rowbot_baselines.make("nmpc", env, qp_fallback="osqp").qp_fallback == "osqp"
