"""Figures of the comparison study, like the paper's Figs. 5-8 (matplotlib, Agg backend).

Each function takes the :class:`rowbot_agents.evaluation.EpisodeRecord` objects of one task and
writes one PNG, returning its path (or ``None`` when the records it needs are missing,
e.g. no MRAC run for Fig. 5). Only the first seed of each (dynamics, controller) pair is
drawn, as the paper shows single runs.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

DYNAMICS_STYLE = {"slow": ("tab:blue", "-"), "fast": ("tab:orange", "-"),
                  "paper": ("tab:green", "-"), None: ("tab:gray", "-")}
DPI = 110
PNG_METADATA = {"Software": None}  # no version string: the same study, the same bytes
LINE_STYLES = ({"ls": "-", "lw": 2.4, "alpha": 0.6}, {"ls": "--", "lw": 1.2},
               {"ls": ":", "lw": 1.4}, {"ls": "-.", "lw": 1.0})
"""One style per curve of a panel, wide-solid under thin-dashed, so coinciding curves
stay visible."""


def _style(dynamics: str | None) -> tuple[str, str]:
    return DYNAMICS_STYLE.get(dynamics, ("tab:purple", "-"))


def first_runs(records: Sequence[Any]) -> dict[tuple[str | None, str], Any]:
    """``(dynamics, policy) -> record`` of the first seed seen for each pair."""
    out: dict[tuple[str | None, str], Any] = {}
    for r in records:
        out.setdefault((r.dynamics, r.policy), r)
    return out


def _dynamics_order(records: Sequence[Any]) -> list[str | None]:
    return list(dict.fromkeys(r.dynamics for r in records))


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, metadata=PNG_METADATA)
    plt.close(fig)
    return path


def _reference_path(record: Any) -> np.ndarray:
    return record.reference[:, 0, :]


WIDTHS = ({"lw": 2.4, "alpha": 0.55}, {"lw": 0.9}, {"lw": 0.9, "alpha": 0.8})
"""Line widths of the presets in Fig. 8: the first wide and pale, the others thin, so a
thin curve inside a wide one shows where the runs coincide."""
ERROR_FLOOR_CM = 1e-3
"""Lower end of Fig. 8's logarithmic error axis [cm] (the error at a sample can be ~0)."""


def fig8_comparison(records: Sequence[Any], labels: Mapping[str, str], path: Path,
                    paper_panels: Mapping[str, tuple[str, str]] | None = None) -> Path | None:
    """Fig. 8: for each controller, the reference and travelled paths (top row) and the
    tracking error over time on a logarithmic axis (bottom row, so that settled errors of
    0.03-1 cm and start errors of 20 cm both show), one line per dynamics preset.

    ``paper_panels`` maps a policy to the letters of the paper's Fig. 8 panels showing it
    (path, error); those columns come first, in that order, and each panel is labelled
    with its letter; other columns get ``–``."""
    runs = first_runs(records)
    policies = list(dict.fromkeys(r.policy for r in records))
    paper_panels = dict(paper_panels or {})
    policies.sort(key=lambda p: (p not in paper_panels,
                                 list(paper_panels).index(p) if p in paper_panels else 0))
    dyn = _dynamics_order(records)
    if not policies:
        return None
    n = len(policies)
    fig, axes = plt.subplots(2, n, figsize=(2.9 * n + 0.6, 6.9), squeeze=False,
                             gridspec_kw={"height_ratios": [1.15, 1.0]})
    kept = [r for r in runs.values() if not r.terminated] or list(runs.values())
    error_max = min(max(100.0 * float(np.max(r.error)) for r in kept), 100.0)
    handles: dict[str, Any] = {}
    for j, policy in enumerate(policies):
        ax_path, ax_err = axes[0, j], axes[1, j]
        ref = None
        for d in dyn:
            r = runs.get((d, policy))
            if r is None:
                continue
            color, ls = _style(d)
            width = WIDTHS[dyn.index(d) % len(WIDTHS)]
            ref = _reference_path(r) if ref is None else ref
            suffix = " (failed)" if r.terminated else ""
            (line,) = ax_path.plot(r.state[:, 0], r.state[:, 1], color=color, ls=ls, **width)
            ax_err.plot(r.time, np.maximum(100.0 * r.error, ERROR_FLOOR_CM), color=color,
                        ls=ls, **width)
            handles.setdefault(f"{d}{suffix} ({'wide' if dyn.index(d) == 0 else 'thin'})",
                               line)
            if r.terminated:
                ax_path.plot(*r.state[-1, :2], "x", color=color, ms=7)
                ax_err.annotate(f"{d}: failed at {r.time[-1]:.1f} s", xy=(0.98, 0.92),
                                xycoords="axes fraction", ha="right", fontsize=7, color=color)
        if ref is not None:  # on top of the paths, so it stays visibly dashed
            (line,) = ax_path.plot(ref[:, 0], ref[:, 1], color="k", ls=(0, (3, 3)), lw=0.9,
                                   zorder=5)
            handles.setdefault("reference (dashed)", line)
        letters = paper_panels.get(policy, ("–", "–"))
        ax_path.set_title(f"({letters[0]}) {labels.get(policy, policy)}: path", fontsize=9)
        ax_err.set_title(f"({letters[1]}) {labels.get(policy, policy)}: error", fontsize=9)
        ax_path.set_aspect("equal", adjustable="datalim")
        ax_path.set_xlabel("x [m]")
        ax_err.set_xlabel("time [s]")
        ax_err.set_yscale("log")
        ax_err.set_ylim(ERROR_FLOOR_CM * 10, error_max * 1.5)
        ax_err.axhline(2.5, color="k", lw=0.6, ls=":")
        ax_err.grid(alpha=0.3, which="both")
        ax_path.grid(alpha=0.3)
        if j == 0:
            ax_path.set_ylabel("y [m]")
            ax_err.set_ylabel("tracking error [cm], log scale")
    dotted = plt.Line2D([], [], color="k", lw=0.6, ls=":")
    fig.legend([*handles.values(), dotted], [*handles, "±2.5 cm band"], loc="lower center",
               ncol=len(handles) + 1, fontsize=8, frameon=False)
    fig.suptitle(f"Comparison of the controllers on {records[0].task} (seed {records[0].seed}). "
                 "Letters: the paper's Fig. 8 panels (our reading: paths a-d, errors e-h on "
                 "the slow system;\nits i, j are the fast runs of MRAC and the adaptive "
                 "dynamic controller, here the orange curves); – : no counterpart. A thin curve "
                 "inside a wide one: the runs coincide",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return _save(fig, path)


THETA_UNITS = ("s", "s", "s·m/rad²", "-", "s/m", "-")
"""Units of θ1..θ6 (eq. 1)."""


def fig6_theta_hat(records: Sequence[Any], policy: str, path: Path,
                   label: str | None = None) -> Path | None:
    """Fig. 6: the estimates θ̂1..θ̂6 of ``policy`` over time, one line per dynamics
    preset, the true θ as dashed lines."""
    runs = {d: r for (d, p), r in first_runs(records).items()
            if p == policy and "theta_hat" in r.internals}
    if not runs:
        return None
    fig, axes = plt.subplots(2, 3, figsize=(10, 5.2), sharex=True)
    for i, ax in enumerate(axes.flat):
        for k, (d, r) in enumerate(runs.items()):
            color, _ = _style(d)
            ax.plot(r.time[1:], r.internals["theta_hat"][:, i], color=color,
                    **LINE_STYLES[k % len(LINE_STYLES)], label=f"θ̂ ({d})")
        true = next(iter(runs.values())).theta[i]
        ax.axhline(true, color="k", ls="--", lw=1.0, label="true θ")
        ax.set_title(f"({'abcdef'[i]}) θ{i + 1}", fontsize=10)
        ax.set_ylabel(f"θ{i + 1} [{THETA_UNITS[i]}]")
        ax.grid(alpha=0.3)
        if i >= 3:
            ax.set_xlabel("time [s]")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"Estimated parameters θ̂ of the {label or policy} controller (black dashed: "
                 "true θ; where one preset's curve hides the other's, they coincide)",
                 fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


MRAC_GAINS = ("k_u", "l_u", "k_omega", "l_omega")


def fig5_mrac_gains(records: Sequence[Any], policy: str, path: Path,
                    label: str | None = None,
                    ideal: Mapping[str, float] | None = None) -> Path | None:
    """Fig. 5: the MRAC gains k_u, l_u, k_ω, l_ω (dimensionless) over time, one line per
    dynamics preset (wide solid, thin dashed, ...: where only one shows, they coincide),
    and the values of eq. 42 ``ideal`` (gain name -> value) as dotted lines."""
    runs = {d: r for (d, p), r in first_runs(records).items()
            if p == policy and all(g in r.internals for g in MRAC_GAINS)}
    if not runs:
        return None
    fig, axes = plt.subplots(2, 2, figsize=(8.5, 5.6), sharex=True)
    for n_ax, (ax, gain) in enumerate(zip(axes.flat, MRAC_GAINS)):
        for k, (d, r) in enumerate(runs.items()):
            color, _ = _style(d)
            ax.plot(r.time[1:], np.ravel(r.internals[gain]), color=color,
                    **LINE_STYLES[k % len(LINE_STYLES)], label=d)
        if ideal and gain in ideal:
            ax.axhline(ideal[gain], color="k", ls=":", lw=1.0, label="eq. 42")
        name = gain.replace("omega", "ω")
        ax.set_title(f"({'abcd'[n_ax]}) {name}", fontsize=10)
        ax.set_ylabel(f"{name} [-]")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"Gains of the {label or policy} controller (Table I). Where one preset's "
                 "curve hides the other's, they coincide", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def fig7_commands(records: Sequence[Any], policies: Sequence[str], labels: Mapping[str, str],
                  path: Path, dynamics: str | None = "slow", notes: str = "") -> Path | None:
    """Fig. 7: the commands u_ref and ω_ref sent to the motor controller over time by
    ``policies`` (the paper: MRAC and adaptive dynamic, slow dynamics); ``notes`` is
    printed under the axes (e.g. what causes the start transient)."""
    runs = first_runs(records)
    chosen = [(p, runs[(dynamics, p)]) for p in policies if (dynamics, p) in runs]
    if not chosen:
        return None
    fig, axes = plt.subplots(2, 1, figsize=(8.5, 5.6), sharex=True)
    for n, (p, r) in enumerate(chosen):
        for k, ax in enumerate(axes):
            ax.plot(r.time[1:], r.command[1:, k], label=labels.get(p, p),
                    **LINE_STYLES[n % len(LINE_STYLES)])
    axes[0].set_ylabel("u_ref [m/s]")
    axes[1].set_ylabel("ω_ref [rad/s]")
    axes[1].set_xlabel("time [s]")
    for k, ax in enumerate(axes):
        ax.set_title(f"({'ab'[k]}) {('u_ref', 'ω_ref')[k]}", fontsize=10, loc="left")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    wrapped = "\n".join(textwrap.fill(part, 135) for part in notes.split("\n")) if notes else ""
    if wrapped:
        fig.text(0.01, 0.005, wrapped, fontsize=7, va="bottom")
    fig.suptitle(f"Commands to the motor controller ({dynamics} dynamics, seed "
                 f"{chosen[0][1].seed})", fontsize=11)
    fig.tight_layout(rect=(0, 0.025 * (wrapped.count("\n") + 1) if wrapped else 0, 1, 1))
    return _save(fig, path)
