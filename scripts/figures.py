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
ERROR_FLOOR_CM = 1e-5
"""The lowest the logarithmic error axis of Fig. 8 goes [cm] (an error sample can be ~0);
its floor is the decade below the smallest error drawn, not lower than this."""
FIG8_COLUMNS = 4
"""Panels per row of Fig. 8 (about 230 px each at a page's ~900 px)."""
PAGE_WIDTH_IN = 8.4
"""Width of the figures meant for a page [in] (924 px at :data:`DPI`)."""


def error_floor_cm(records: Sequence[Any]) -> float:
    """The lower end of Fig. 8's error axis [cm]: the decade below the smallest error of
    ``records`` (at least :data:`ERROR_FLOOR_CM`)."""
    smallest = min((float(np.min(100.0 * r.error[np.isfinite(r.error)]))
                    for r in records if np.isfinite(r.error).any()), default=1.0)
    return max(10.0 ** np.floor(np.log10(max(smallest, ERROR_FLOOR_CM))), ERROR_FLOOR_CM)


def fig8_comparison(records: Sequence[Any], labels: Mapping[str, str], path: Path,
                    paper_panels: Mapping[str, tuple[str, str]] | None = None,
                    tolerance_cm: float = 2.5) -> Path | None:
    """Fig. 8, laid out for a page: the reference and travelled paths of each controller
    in a grid (top, all on the same axes), then the tracking error of each controller
    over time in a grid of the same layout, on shared logarithmic axes whose floor is the
    decade below the smallest error (so settled errors of 0.001-1 cm and start errors of
    20 cm all show), the ±``tolerance_cm`` band shaded. One line per dynamics preset in
    every panel (the first wide and pale, the others thin).

    ``paper_panels`` maps a policy to the letters of the paper's Fig. 8 panels showing it
    (path, error); those controllers come first, in that order, their panels titled
    ``(letter) name``; the others have no letter."""
    runs = first_runs(records)
    policies = list(dict.fromkeys(r.policy for r in records))
    paper_panels = dict(paper_panels or {})
    policies.sort(key=lambda p: (p not in paper_panels,
                                 list(paper_panels).index(p) if p in paper_panels else 0))
    dyn = _dynamics_order(records)
    if not policies:
        return None
    n = len(policies)
    cols = min(n, FIG8_COLUMNS)
    rows = -(-n // cols)
    fig = plt.figure(figsize=(PAGE_WIDTH_IN, 2.25 * rows * 2 + 1.2), layout="constrained")
    top, bottom = fig.subfigures(2, 1, height_ratios=[1.08, 1.0])
    path_axes = top.subplots(rows, cols, sharex=True, sharey=True, squeeze=False)
    err_axes = bottom.subplots(rows, cols, sharex=True, sharey=True, squeeze=False)
    kept = [r for r in runs.values() if not r.terminated] or list(runs.values())
    error_max = min(max(100.0 * float(np.nanmax(r.error)) for r in kept), 100.0)
    floor = error_floor_cm(list(runs.values()))
    handles: dict[str, Any] = {}
    for j, policy in enumerate(policies):
        ax_path, ax_err = path_axes[j // cols, j % cols], err_axes[j // cols, j % cols]
        ref = None
        for d in dyn:
            r = runs.get((d, policy))
            if r is None:
                continue
            color, ls = _style(d)
            width = WIDTHS[dyn.index(d) % len(WIDTHS)]
            ref = _reference_path(r) if ref is None else ref
            (line,) = ax_path.plot(r.state[:, 0], r.state[:, 1], color=color, ls=ls, **width)
            ax_err.plot(r.time, np.maximum(100.0 * r.error, floor), color=color, ls=ls,
                        **width)
            handles.setdefault(f"{d} dynamics ({'wide' if dyn.index(d) == 0 else 'thin'})",
                               line)
            if r.terminated:
                (cross,) = ax_path.plot(*r.state[-1, :2], "x", color=color, ms=7)
                handles.setdefault("run failed (×)", cross)
                ax_err.annotate(f"{d}: failed at {r.time[-1]:.1f} s", xy=(0.97, 0.92),
                                xycoords="axes fraction", ha="right", fontsize=7, color=color)
        if ref is not None:  # on top of the paths, so it stays visibly dashed
            (line,) = ax_path.plot(ref[:, 0], ref[:, 1], color="k", ls=(0, (3, 3)), lw=0.9,
                                   zorder=5)
            handles.setdefault("reference (dashed)", line)
        name = labels.get(policy, policy)
        letters = paper_panels.get(policy)
        ax_path.set_title(f"({letters[0]}) {name}" if letters else name, fontsize=9)
        ax_err.set_title(f"({letters[1]}) {name}: error" if letters else f"{name}: error",
                         fontsize=9)
        ax_path.set_aspect("equal", adjustable="box")
        ax_err.set_yscale("log")
        ax_err.set_ylim(floor, error_max * 1.5)
        ax_err.axhspan(floor, tolerance_cm, color="tab:green", alpha=0.07, lw=0)
        band = ax_err.axhline(tolerance_cm, color="tab:green", lw=1.0)
        handles.setdefault(f"±{tolerance_cm:g} cm band (shaded below)", band)
        ax_err.grid(alpha=0.3, which="major")
        ax_path.grid(alpha=0.3)
    for k in range(n, rows * cols):
        path_axes[k // cols, k % cols].set_visible(False)
        err_axes[k // cols, k % cols].set_visible(False)
    for ax in path_axes[-1]:
        ax.set_xlabel("x [m]")
    for ax in err_axes[-1]:
        ax.set_xlabel("time [s]")
    for k in range(n, rows * cols):  # the last row's x labels on the panels above a gap
        path_axes[k // cols - 1, k % cols].set_xlabel("x [m]")
        path_axes[k // cols - 1, k % cols].xaxis.set_tick_params(labelbottom=True)
        err_axes[k // cols - 1, k % cols].set_xlabel("time [s]")
        err_axes[k // cols - 1, k % cols].xaxis.set_tick_params(labelbottom=True)
    for ax in path_axes[:, 0]:
        ax.set_ylabel("y [m]")
    for ax in err_axes[:, 0]:
        ax.set_ylabel("error [cm]")
    top.suptitle(f"Paths of h on {records[0].task} (seed {records[0].seed}); (a)-(h): the "
                 "paper's Fig. 8 panels (our reading)", fontsize=10)
    bottom.suptitle("Tracking error |h - h_d(t)|, log scale, same axes in every panel",
                    fontsize=10)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=min(len(handles), 3), fontsize=8, frameon=False)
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
                    ideal: Mapping[str, float] | None = None,
                    ideal_label: str = "eq. 42") -> Path | None:
    """Fig. 5: the MRAC gains k_u, l_u, k_ω, l_ω (dimensionless) over time, one line per
    dynamics preset (wide solid, thin dashed, ...: where only one shows, they coincide),
    and the values of eq. 42 ``ideal`` (gain name -> value) as dotted lines labelled
    ``ideal_label`` (say what eq. 42 is evaluated at). The axes fit the gains: a value of
    eq. 42 outside them is an arrow and its number at the edge, not a squashed panel."""
    runs = {d: r for (d, p), r in first_runs(records).items()
            if p == policy and all(g in r.internals for g in MRAC_GAINS)}
    if not runs:
        return None
    fig, axes = plt.subplots(2, 2, figsize=(PAGE_WIDTH_IN, 5.6), sharex=True,
                             layout="constrained")
    for n_ax, (ax, gain) in enumerate(zip(axes.flat, MRAC_GAINS)):
        for k, (d, r) in enumerate(runs.items()):
            color, _ = _style(d)
            ax.plot(r.time[1:], np.ravel(r.internals[gain]), color=color,
                    **LINE_STYLES[k % len(LINE_STYLES)], label=f"{d} dynamics")
        low, high = ax.get_ylim()
        if ideal and gain in ideal:
            value = ideal[gain]
            ax.axhline(value, color="k", ls=":", lw=1.0, label=ideal_label)
            if not low <= value <= high:  # keep the gains' own range, point to the value
                ax.set_ylim(low, high)
                below = value < low
                ax.annotate(f"{ideal_label.split(':')[0]}: {value:.2f} "
                            f"({'below' if below else 'above'})", xy=(0.5, 0.0 if below else 1.0),
                            xytext=(0.5, 0.14 if below else 0.86), xycoords="axes fraction",
                            ha="center", va="center", fontsize=8,
                            arrowprops={"arrowstyle": "->", "lw": 0.8})
        name = gain.replace("omega", "ω")
        ax.set_title(f"({'abcd'[n_ax]}) {name}", fontsize=10)
        ax.set_ylabel(f"{name} (dimensionless)")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    fig.legend(*axes.flat[0].get_legend_handles_labels(), loc="outside lower center",
               ncol=3, fontsize=8, frameon=False)
    fig.suptitle(f"Gains of the {label or policy} controller (Table I). Where one preset's "
                 "curve hides the other's, they coincide", fontsize=10)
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
