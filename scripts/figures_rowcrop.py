"""Figures of the comparison study on the row-crop task (matplotlib, Agg backend).

* :func:`field_paths`: the field with each controller's travelled path and the weeds it
  missed, one panel per controller, for one seed;
* :func:`lateral_along_rows`: the true lateral error against the distance along each row,
  one panel per row, one curve per controller, for the same seed.

Both read only :class:`rowbot_agents.evaluation.EpisodeRecord` objects (their ``state`` and
``task_data``); :func:`write` draws both into a folder, as ``rowbot-compare`` does.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .figures import DPI, LINE_STYLES, PAGE_WIDTH_IN, PNG_METADATA, plt

COLORS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown",
          "tab:pink", "tab:gray", "tab:cyan", "black")
"""One colour per controller in the lateral-error figure (no olive: it reads as the crop)."""
PATH_COLOR = "tab:blue"
"""The path of h in every panel of the field figure (one controller per panel)."""
FIELD_COLUMNS = 2
MARGIN_CM = 2.5
"""±2.5 cm: the nozzle margin (array half-width 7.5 cm minus the weed band's 5 cm)."""
COINCIDE_CM = 0.1
"""Two curves of the lateral-error figure closer than this everywhere [cm] are said to
coincide in its note (they cannot be told apart at the figure's scale)."""


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, metadata=PNG_METADATA)
    plt.close(fig)
    return path


def chosen_runs(records: Sequence[Any], dynamics: str | None = "slow") -> list[Any]:
    """One run per controller, in first-seen order: the first seed of ``dynamics`` (or of
    the first dynamics present), each with row-crop data."""
    recs = [r for r in records if r.task_data.get("row") is not None]
    if not recs:
        return []
    present = list(dict.fromkeys(r.dynamics for r in recs))
    dyn = dynamics if dynamics in present else present[0]
    seed = next(r.seed for r in recs if r.dynamics == dyn)
    out: dict[str, Any] = {}
    for r in recs:
        if r.dynamics == dyn and r.seed == seed:
            out.setdefault(r.policy, r)
    return list(out.values())


def along_row(record: Any, row: int) -> tuple[np.ndarray, np.ndarray]:
    """Distance along ``row`` from its entry [m] and the true lateral error [m] of the
    samples of ``record`` inside that row."""
    data = record.task_data
    inside = np.asarray(data["row"]) == row
    entry, exit_ = np.asarray(data["row_lines"][row], dtype=np.float64)
    direction = (exit_ - entry) / np.linalg.norm(exit_ - entry)
    h = record.state[inside, :2]
    return (h - entry) @ direction, np.asarray(data["lateral_error"])[inside]


def field_paths(records: Sequence[Any], labels: Mapping[str, str], path: Path,
                dynamics: str | None = "slow") -> Path | None:
    """The field (crop rows, route), each controller's travelled path of h (blue in every
    panel), its treated (green dots) and missed (red crosses) weeds: one panel per
    controller, two columns, laid out for a page."""
    runs = chosen_runs(records, dynamics)
    if not runs:
        return None
    n = len(runs)
    cols = min(n, FIELD_COLUMNS)
    nrows = -(-n // cols)
    route = runs[0].task_data["route_xy"]
    span = np.ptp(route, axis=0)
    panel_w = PAGE_WIDTH_IN / cols
    panel_h = min(max(0.8, panel_w * span[1] / max(span[0], 1e-9)), 2.4) + 0.55
    fig, axes = plt.subplots(nrows, cols, figsize=(PAGE_WIDTH_IN, panel_h * nrows + 1.1),
                             squeeze=False, sharex=True, sharey=True, layout="constrained")
    flat = list(axes.flat)
    for ax in flat[n:]:
        fig.delaxes(ax)
    for k, (ax, r) in enumerate(zip(flat, runs)):
        data = r.task_data
        for i, (a, b) in enumerate(data["row_lines"]):
            ax.plot([a[0], b[0]], [a[1], b[1]], color="yellowgreen", lw=3.0, alpha=0.5,
                    label="crop row" if i == 0 else None, zorder=1)
        ax.plot(*data["route_xy"].T, color="k", ls=(0, (3, 3)), lw=0.8, label="route",
                zorder=3)
        ax.plot(r.state[:, 0], r.state[:, 1], color=PATH_COLOR, lw=1.1, label="path of h",
                zorder=2)
        xy, treated = data["weeds_xy"], data["weeds_treated"]
        missed = ~treated
        ax.plot(*xy[treated].T, ".", color="forestgreen", ms=2.0, label="treated weed",
                zorder=4)
        ax.plot(*xy[missed].T, "x", color="red", ms=4, mew=1.0, label="missed weed", zorder=5)
        status = "finished" if r.metrics.get("finished") else (
            f"ended at {r.time[-1]:.1f} s")
        ax.set_title(f"({'abcdefghijklmnop'[k % 16]}) {labels.get(r.policy, r.policy)}: "
                     f"{int(missed.sum())} of {len(xy)} weeds missed,\nlateral RMS "
                     f"{100 * r.metrics.get('lateral_rms', np.nan):.2f} cm, {status}",
                     fontsize=8, loc="left")
        ax.set_aspect("equal", adjustable="box")
        ax.set_ylabel("y [m]")
        ax.grid(alpha=0.3)
        if k >= n - cols:  # the lowest panel of its column
            ax.set_xlabel("x [m]")
            ax.xaxis.set_tick_params(labelbottom=True)
    fig.legend(*flat[0].get_legend_handles_labels(), loc="outside lower center", ncol=5,
               fontsize=8, frameon=False)
    fig.suptitle(f"{runs[0].task}: paths of h and missed weeds ({runs[0].dynamics} dynamics, "
                 f"seed {runs[0].seed}). At this scale a path covers the route: the lateral "
                 "errors\nof about 1 cm are in the next figure", fontsize=9)
    return _save(fig, path)


def coinciding(runs: Sequence[Any], labels: Mapping[str, str],
               tolerance_cm: float = COINCIDE_CM) -> list[tuple[str, str, float]]:
    """Pairs of controllers whose lateral errors inside the rows differ by less than
    ``tolerance_cm`` at every common sample: ``(label, label, max difference [cm])``."""
    out = []
    for i, a in enumerate(runs):
        for b in runs[i + 1:]:
            ra, rb = np.asarray(a.task_data["row"]), np.asarray(b.task_data["row"])
            n = min(len(ra), len(rb))
            both = (ra[:n] >= 0) & (ra[:n] == rb[:n])
            if not both.any():
                continue
            diff = 100 * np.max(np.abs(np.asarray(a.task_data["lateral_error"])[:n][both]
                                       - np.asarray(b.task_data["lateral_error"])[:n][both]))
            if diff < tolerance_cm:
                out.append((labels.get(a.policy, a.policy), labels.get(b.policy, b.policy),
                            float(diff)))
    return out


def lateral_along_rows(records: Sequence[Any], labels: Mapping[str, str], path: Path,
                       dynamics: str | None = "slow") -> Path | None:
    """The true lateral error [cm] against the distance along each row [m], one panel per
    row, one curve per controller (distinct colours and line styles, one legend for all
    panels under them), the ±2.5 cm nozzle margin dotted; a note names the curves that
    coincide (hide each other)."""
    runs = chosen_runs(records, dynamics)
    if not runs:
        return None
    n_rows = len(runs[0].task_data["row_lines"])
    cols = min(n_rows, 2)
    nrows = -(-n_rows // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(PAGE_WIDTH_IN, 2.7 * nrows + 2.0),
                             squeeze=False, sharey=True, layout="constrained")
    for i in range(n_rows):
        ax = axes[i // cols, i % cols]
        for k, r in enumerate(runs):
            s, e = along_row(r, i)
            style = LINE_STYLES[k % len(LINE_STYLES)]
            ax.plot(s, 100 * e, color=COLORS[k % len(COLORS)], label=labels.get(r.policy,
                                                                                r.policy),
                    **style)
        for sign in (-1, 1):
            ax.axhline(sign * MARGIN_CM, color="k", lw=0.7, ls=":",
                       label=f"±{MARGIN_CM:g} cm nozzle margin" if sign > 0 else None)
        direction = "start to end" if i % 2 == 0 else "end to start"
        ax.set_title(f"({'abcdefghijklmnop'[i % 16]}) row {i} (driven {direction})",
                     fontsize=9, loc="left")
        ax.set_xlabel("distance along the row from its entry [m]")
        ax.set_ylabel("lateral error [cm]")
        ax.grid(alpha=0.3)
    for j in range(n_rows, nrows * cols):
        axes[j // cols, j % cols].set_visible(False)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center",
               ncol=4, fontsize=8, frameon=False)
    same = coinciding(runs, labels)
    note = ("Curves within {:g} cm of each other everywhere (one hides the other): "
            .format(COINCIDE_CM) + "; ".join(f"{a} and {b} (max {d:.3f} cm)"
                                             for a, b, d in same) + ".") if same else (
        f"No two curves are within {COINCIDE_CM:g} cm of each other everywhere.")
    text = (f"{runs[0].task}: true lateral error of h while the route is inside a row (left "
            f"of the driving direction positive; {runs[0].dynamics} dynamics, seed "
            f"{runs[0].seed}). A distance below 0 or a curve ending early: h lags behind "
            "the route (spraying follows the route's row). " + note)
    fig.suptitle(textwrap.fill(text, 150), fontsize=8)
    return _save(fig, path)


def write(records: Sequence[Any], labels: Mapping[str, str], out: Path,
          task: str = "row_crop") -> list[Path]:
    """Both figures of the row-crop task into ``out``: ``field_<task>.png`` and
    ``lateral_<task>.png`` (none when the records hold no row-crop data)."""
    made = [field_paths(records, labels, out / f"field_{task}.png"),
            lateral_along_rows(records, labels, out / f"lateral_{task}.png")]
    return [p for p in made if p is not None]
