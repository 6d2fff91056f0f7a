"""The paper's findings (sec. IV) and its conclusion (sec. V, finding 6), each checked against the study's table.

Each check reads the aggregated rows of :func:`rowbot_agents.evaluation.aggregate` for one task
and returns a :class:`Finding`: ``reproduced``, ``partly reproduced``, ``not
reproduced`` or ``not checked`` (the study lacks a controller or dynamics it needs),
with the numbers it compared. Tracking errors are compared on the median over seeds of
the settled RMS error (the table's "settled median" column), so that one failed run
does not decide a comparison of typical runs; failures are counted separately and are
part of each verdict. The thresholds are stated with each claim; they are fixed here,
not tuned to the results.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

REPRODUCED, NOT_REPRODUCED, NOT_CHECKED = "reproduced", "not reproduced", "not checked"
PARTLY = "partly reproduced"
"""A claim that holds in the typical run but not in all (failures), or a two-part claim
of which one part holds (finding 4)."""

METRIC = "settled_rms"
"""The tracking error the findings compare: the RMS error over the second half of each
run. The first seconds of every run are dominated by the start from rest, where the
acceleration limit of the slow dynamics, not the controller, sets the error (the robot
needs 1.2 s at 0.3 m/s^2 to reach the reference speed of 0.36 m/s)."""
KINEMATIC_RATIO = 1.5
"""Finding 1: 'not enough' = settled error at least this many times the dynamic
controller's, or ..."""
BAND_MAJORITY = 0.5
"""Finding 1: ... inside the ±2.5 cm band less than this fraction of the time."""
GOOD_BAND = 0.025
"""Finding 2: 'good' = settled error inside the ±2.5 cm nozzle margin."""
MRAC_GAIN_RATIO = 0.5
"""Finding 4: 'improves greatly' = settled error on fast dynamics at most this times slow."""
SAME_TOLERANCE = 0.2
"""Finding 4: 'about the same' = settled errors on slow and fast within this relative change."""
THETA_CONVERGED = 0.1
"""Finding 5: 'converges' = final ||θ̂ - θ|| / ||θ|| below this, down from the start."""
FAILED_MAJORITY = 0.5
"""Finding 6: a preset on which a compared controller fails from more than this fraction
of the starts says nothing about typical runs (the median run is a failure): the claim is
not checked there."""
VERY_SLOW = "very_slow"
"""Finding 6: the preset for the paper's 'very slow system'. The default study does not
run it: with the default gains (tuned on ``slow``) MRAC and the adaptive dynamic
controller fail there from every start (its yaw cap, 0.87 rad/s², is below the 1.31 rad/s²
the figure eight needs). The claim's second half is then checked on ``slow``, the slowest
preset of the study, and the evidence says so."""


@dataclass(frozen=True)
class Finding:
    number: int
    claim: str
    status: str
    evidence: str


def _cm(x: float) -> str:
    return f"{100.0 * x:.2f} cm"


class _Table:
    """Lookup of aggregated rows of one task by (dynamics, policy)."""

    def __init__(self, rows: Sequence[Mapping[str, Any]]) -> None:
        self.rows = {(r["dynamics"], r["policy"]): r for r in rows}

    def get(self, dynamics: str, policy: str) -> Mapping[str, Any] | None:
        return self.rows.get((dynamics, policy))

    def missing(self, needs: Sequence[tuple[str, str]]) -> str | None:
        absent = [f"{p} on {d} dynamics" for d, p in needs if (d, p) not in self.rows]
        return f"the study has no run of {', '.join(absent)}" if absent else None


def _check(number: int, claim: str, table: _Table, needs: Sequence[tuple[str, str]],
           test: Any) -> Finding:
    missing = table.missing(needs)
    if missing:
        return Finding(number, claim, NOT_CHECKED, missing)
    ok, evidence = test(*(table.get(d, p) for d, p in needs))
    status = ok if isinstance(ok, str) else (REPRODUCED if ok else NOT_REPRODUCED)
    return Finding(number, claim, status, evidence)


def _fails(row: Mapping[str, Any]) -> str:
    return f"{round(row['failed'] * row['n'])}/{row['n']} failed"


def _err(row: Mapping[str, Any]) -> float:
    """The median settled error over seeds (the mean if the row has no median)."""
    return row.get(f"{METRIC}_median", row[METRIC])


def finding_1(kin: Mapping, dyn: Mapping) -> tuple[bool, str]:
    ratio = _err(kin) / max(_err(dyn), 1e-12)
    ok = (ratio >= KINEMATIC_RATIO or kin["within_tol"] < BAND_MAJORITY or kin["failed"] > 0)
    return ok, (f"settled RMS (median): kinematic {_cm(_err(kin))} vs dynamic (θ̂0) "
                f"{_cm(_err(dyn))} (x{ratio:.2f}; 'not enough' needs x{KINEMATIC_RATIO}, "
                f"or less than {BAND_MAJORITY:.0%} of the time in the band, or a failure); "
                f"kinematic in band {kin['within_tol']:.0%}, {_fails(kin)}")


def finding_2(kin: Mapping, dyn: Mapping, dyn_true: Mapping) -> tuple[str, str]:
    typical = _err(dyn) <= GOOD_BAND and _err(dyn) < _err(kin)
    status = (REPRODUCED if dyn["failed"] == 0 else PARTLY) if typical else NOT_REPRODUCED
    return status, (f"settled RMS (median): dynamic (θ̂0) {_cm(_err(dyn))} ('good' needs <= "
                    f"{_cm(GOOD_BAND)} and below the kinematic {_cm(_err(kin))}; partly if "
                    f"some runs fail), {_fails(dyn)}; in band {dyn['within_tol']:.0%} of "
                    f"the time; for reference, dynamic (true θ) {_cm(_err(dyn_true))}, "
                    f"{_fails(dyn_true)}")


def finding_3(dyn: Mapping, ada: Mapping) -> tuple[bool, str]:
    ok = _err(ada) < _err(dyn) and ada["failed"] <= dyn["failed"]
    return ok, (f"settled RMS (median): adaptive dynamic {_cm(_err(ada))} vs dynamic (θ̂0) "
                f"{_cm(_err(dyn))} (needs lower, with no more failures); adaptive "
                f"{_fails(ada)}, dynamic {_fails(dyn)}; θ̂ error at the end "
                f"{ada.get('theta_err_final', float('nan')):.3f} (start "
                f"{ada.get('theta_err_start', float('nan')):.3f})")


def finding_4(mrac_slow: Mapping, mrac_fast: Mapping, ada_slow: Mapping,
              ada_fast: Mapping) -> tuple[str, str]:
    mrac_ratio = _err(mrac_fast) / max(_err(mrac_slow), 1e-12)
    ada_ratio = _err(ada_fast) / max(_err(ada_slow), 1e-12)
    mrac_ok = mrac_ratio <= MRAC_GAIN_RATIO
    ada_ok = abs(ada_ratio - 1.0) <= SAME_TOLERANCE
    status = {2: REPRODUCED, 1: PARTLY, 0: NOT_REPRODUCED}[int(mrac_ok) + int(ada_ok)]
    return status, (
        f"settled RMS (median): MRAC slow {_cm(_err(mrac_slow))} -> fast "
        f"{_cm(_err(mrac_fast))} "
        f"(x{mrac_ratio:.2f}, 'greatly' needs <= x{MRAC_GAIN_RATIO}: "
        f"{'yes' if mrac_ok else 'no'}); adaptive dynamic slow {_cm(_err(ada_slow))} "
        f"-> fast {_cm(_err(ada_fast))} (x{ada_ratio:.2f}, 'about the same' needs "
        f"within ±{SAME_TOLERANCE:.0%}: {'yes' if ada_ok else 'no'}); on slow dynamics MRAC "
        f"{_fails(mrac_slow)}, adaptive dynamic {_fails(ada_slow)}")


def finding_5(*rows: Mapping) -> tuple[bool, str]:
    parts, ok = [], True
    for row in rows:
        start, end = row.get("theta_err_start"), row.get("theta_err_final")
        if start is None or end is None:
            return False, "the adaptive runs recorded no θ̂"
        converged = end < THETA_CONVERGED and end < start
        ok &= converged
        per = [(i, row[f"theta{i}_err"]) for i in range(1, 7) if f"theta{i}_err" in row]
        off = ", ".join(f"θ{i} off by {e:.0%}" for i, e in per if e >= THETA_CONVERGED)
        parts.append(f"{row['dynamics']}: ||θ̂-θ||/||θ|| {start:.3f} -> {end:.3f} "
                     f"({'converged' if converged else 'not converged'}"
                     + (f"; {off}" if off else "") + ")")
    return ok, "; ".join(parts) + (f" (converged = below {THETA_CONVERGED} at the end of "
                                   f"the run; per parameter: within {THETA_CONVERGED:.0%})")


def finding_6(table: _Table, roles: Mapping[str, str]) -> Finding:
    """The paper's conclusion: (a) MRAC best of the paper's four controllers on the fairly
    slow system (``slow``), (b) the adaptive dynamic controller equal or better than MRAC on the very
    slow one (``very_slow`` when the study ran it and the two controllers hold there, else
    ``slow``, said in the evidence)."""
    mrac, ada = roles["mrac"], roles["adaptive"]
    missing = table.missing([("slow", mrac), ("slow", ada)])
    if missing:
        return Finding(6, CLAIMS[6], NOT_CHECKED, missing)
    paper = {roles[k] for k in ("kinematic", "dynamic", "adaptive", "mrac")}
    # the paper's four controllers (not the known-model reference nor learned agents)
    slow = {p: r for (d, p), r in table.rows.items() if d == "slow" and p in paper}
    fails = {p: r["failed"] for p, r in slow.items()}
    best = min(slow, key=lambda p: (fails[p] > FAILED_MAJORITY, _err(slow[p])))
    m = slow[mrac]
    a_ok = best == mrac or (_err(m) <= _err(slow[best]) and m["failed"] <= slow[best]["failed"])
    others = ", ".join(f"{p} {_cm(_err(r))}" for p, r in slow.items() if p != mrac)
    part_a = (f"(a) slow: MRAC {_cm(_err(m))}, {_fails(m)}; best is {best} "
              f"({'yes' if a_ok else 'no'}: MRAC must be lowest, no more failures; others: "
              f"{others})")
    vs_m, vs_a = table.get(VERY_SLOW, mrac), table.get(VERY_SLOW, ada)
    where, note = VERY_SLOW, ""
    if vs_m is None or vs_a is None:
        where, note = "slow", (f"{VERY_SLOW} not in the study (the defaults fail there: "
                               f"see scripts/findings.py VERY_SLOW), checked on slow")
    elif max(vs_m["failed"], vs_a["failed"]) > FAILED_MAJORITY:
        where, note = "slow", (f"not checked on {VERY_SLOW}: MRAC {_fails(vs_m)}, adaptive "
                               f"dynamic {_fails(vs_a)} there (more than "
                               f"{FAILED_MAJORITY:.0%} of the starts), checked on slow")
    rm, ra = (table.get(where, mrac), table.get(where, ada))
    b_ok = _err(ra) <= _err(rm) and ra["failed"] <= rm["failed"]
    part_b = (f"(b) {where}: adaptive dynamic {_cm(_err(ra))}, {_fails(ra)} vs MRAC "
              f"{_cm(_err(rm))}, {_fails(rm)} ({'yes' if b_ok else 'no'}: equal or better, "
              f"no more failures)" + (f"; {note}" if note else ""))
    fast_m, fast_a = table.get("fast", mrac), table.get("fast", ada)
    extra = "" if fast_m is None or fast_a is None else (
        f"; the other reading (the paper's two settings, Fig. 8 i-j = fast as 'fairly "
        f"slow'): fast MRAC {_cm(_err(fast_m))} vs adaptive dynamic {_cm(_err(fast_a))}")
    status = {2: REPRODUCED, 1: PARTLY, 0: NOT_REPRODUCED}[int(a_ok) + int(b_ok)]
    return Finding(6, CLAIMS[6], status, f"settled RMS (median): {part_a}; {part_b}{extra}")


CLAIMS = {
    1: "The kinematic controller alone is not enough with slow dynamics (Fig. 8 a, e).",
    2: "The dynamic controller is good given a fairly accurate θ̂ (the paper's θ̂0, slow "
       "dynamics).",
    3: "The adaptive dynamic controller improves on the dynamic controller as θ̂ adapts "
       "(slow dynamics).",
    4: "MRAC improves greatly when the dynamics are faster, while the adaptive dynamic "
       "controller stays about the same (Fig. 8 i, j).",
    5: "θ̂ converges to the true θ in simulation on the figure eight (sec. IV).",
    6: "MRAC performs best of all controllers on a system with fairly slow dynamics, while "
       "the adaptive dynamic controller is equal or better on a very slow system (sec. V).",
}


def check_findings(rows: Sequence[Mapping[str, Any]], names: Mapping[str, str]) -> list[Finding]:
    """The six findings for the rows of one task. ``names`` maps the roles ``kinematic``,
    ``dynamic``, ``dynamic_true``, ``adaptive``, ``mrac`` to the study's policy names."""
    t = _Table(rows)
    kin, dyn, true, ada, mrac = (names[k] for k in
                                 ("kinematic", "dynamic", "dynamic_true", "adaptive", "mrac"))
    # finding 5 on every dynamics preset the adaptive controller ran on
    theta_rows = [(d, p) for d, p in t.rows if p == ada] or [("slow", ada)]
    return [
        _check(1, CLAIMS[1], t, [("slow", kin), ("slow", dyn)], finding_1),
        _check(2, CLAIMS[2], t, [("slow", kin), ("slow", dyn), ("slow", true)], finding_2),
        _check(3, CLAIMS[3], t, [("slow", dyn), ("slow", ada)], finding_3),
        _check(4, CLAIMS[4], t, [("slow", mrac), ("fast", mrac), ("slow", ada), ("fast", ada)],
               finding_4),
        _check(5, CLAIMS[5], t, theta_rows, finding_5),
        finding_6(t, names),
    ]


def findings_markdown(task: str, findings: Sequence[Finding]) -> str:
    lines = [f"### Findings on {task}", ""]
    for f in findings:
        lines.append(f"{f.number}. **{f.status.upper()}**: {f.claim}  ")
        lines.append(f"   {f.evidence}")
    return "\n".join(lines)


# ------------------------------------------------------------------ the row-crop task
MET, NOT_MET = "met", "not met"
"""Verdicts of the row-crop task's bars (issue 10), which are the project's targets, not
the paper's claims; the third (finding 9) is the paper's reason for adaptation and gets
the paper's verdicts."""
TREATED_TARGET = 0.99
"""Finding 8: the best baseline treats at least this fraction of the weeds (mean over
the seeds)."""
ROW_GROWTH = 0.2
"""Finding 9: a lateral RMS error in the last row more than (1 + this) times the first
row's 'grows'; at most (1 + this) times is 'no worse'. The rows' errors differ by tens of
per cent from row to row through the drift and the GNSS errors alone, so a smaller
threshold would read noise as a trend."""
ROWCROP_BASELINES = ("kinematic", "dynamic", "dynamic_true", "adaptive", "mrac",
                     "pure_pursuit")
"""The roles of finding 7: every paper baseline (with the known-model reference) and pure
pursuit."""

ROWCROP_CLAIMS = {
    7: "Every paper baseline and pure pursuit finishes the default field from every study "
       "seed (issue 10).",
    8: f"The best baseline treats at least {TREATED_TARGET:.0%} of the weeds under the "
       f"default realities (issue 10).",
    9: "Adaptation pays over a whole field with the tank emptying: the adaptive dynamic "
       "controller's lateral error in the last row is no worse than in the first, while "
       "the fixed-θ̂ dynamic controller's grows (the paper's sec. I).",
}


def _rows_of(table: _Table, policy: str) -> list[Mapping[str, Any]]:
    return [r for (d, p), r in table.rows.items() if p == policy]


def finding_7(table: _Table, roles: Mapping[str, str]) -> Finding:
    names = [roles[k] for k in ROWCROP_BASELINES if k in roles]
    missing = [n for n in names if not _rows_of(table, n)]
    if missing:
        return Finding(7, ROWCROP_CLAIMS[7], NOT_CHECKED,
                       f"the study has no row-crop run of {', '.join(missing)}")
    parts, ok = [], True
    for name in names:
        for row in _rows_of(table, name):
            done = round(row.get("finished", 0.0) * row["n"])
            ok &= done == row["n"]
            parts.append(f"{name} ({row['dynamics']}) {done}/{row['n']}")
    return Finding(7, ROWCROP_CLAIMS[7], MET if ok else NOT_MET,
                   "runs that reached the route's end: " + ", ".join(parts))


def finding_8(table: _Table, roles: Mapping[str, str]) -> Finding:
    names = [roles[k] for k in ROWCROP_BASELINES if k in roles]
    rows = [r for n in names for r in _rows_of(table, n) if "weeds_treated" in r]
    if not rows:
        return Finding(8, ROWCROP_CLAIMS[8], NOT_CHECKED, "the study has no row-crop run")
    best = max(rows, key=lambda r: (r.get("finished", 0.0), r["weeds_treated"]))
    ok = best["weeds_treated"] >= TREATED_TARGET and best.get("finished", 0.0) == 1.0
    others = ", ".join(f"{r['policy']} ({r['dynamics']}) {100 * r['weeds_treated']:.1f} %"
                       for r in rows if r is not best)
    note = "" if ok else (" None reaches the target: switch the realities off one at a time "
                          "to see which costs what (docs/comparison.md, 'Row crop').")
    return Finding(8, ROWCROP_CLAIMS[8], MET if ok else NOT_MET,
                   f"weeds treated (mean over seeds): best {best['policy']} "
                   f"({best['dynamics']}) {100 * best['weeds_treated']:.1f} % ± "
                   f"{100 * best.get('weeds_treated_std', 0.0):.1f}, "
                   f"{best['weeds_missed']:.1f} missed, lateral RMS "
                   f"{_cm(best['lateral_rms'])} (target {TREATED_TARGET:.0%}); {others}."
                   + note)


def _row_trend(row: Mapping[str, Any]) -> tuple[float, float, int] | None:
    """(first row's, last row's lateral RMS [m], number of rows) of an aggregated row (mean
    over seeds), or None without per-row errors."""
    per = sorted(int(k[len("lateral_rms_row"):]) for k in row
                 if k.startswith("lateral_rms_row") and k[len("lateral_rms_row"):].isdigit())
    if len(per) < 2:
        return None
    return row[f"lateral_rms_row{per[0]}"], row[f"lateral_rms_row{per[-1]}"], len(per)


def finding_9(table: _Table, roles: Mapping[str, str]) -> Finding:
    dyn, ada = roles["dynamic"], roles["adaptive"]
    pairs = [(d, table.get(d, dyn), table.get(d, ada)) for d, p in table.rows if p == ada]
    pairs = [(d, a, b) for d, a, b in pairs if a is not None and b is not None]
    trends = [(d, _row_trend(a), _row_trend(b)) for d, a, b in pairs]
    trends = [(d, a, b) for d, a, b in trends if a is not None and b is not None]
    if not trends:
        return Finding(9, ROWCROP_CLAIMS[9], NOT_CHECKED,
                       f"the study has no row-crop run of both {dyn} and {ada} on a field of "
                       f"two rows or more")
    verdicts, grew, parts = [], [], []
    for d, (d_first, d_last, n_rows), (a_first, a_last, _) in trends:
        d_ratio = d_last / max(d_first, 1e-12)
        a_ratio = a_last / max(a_first, 1e-12)
        ada_ok = a_ratio <= 1.0 + ROW_GROWTH
        dyn_grows = d_ratio > 1.0 + ROW_GROWTH
        verdicts.append(int(ada_ok) + int(dyn_grows))
        grew.append(dyn_grows)
        parts.append(f"{d}, {n_rows} rows: adaptive dynamic {_cm(a_first)} -> {_cm(a_last)} "
                     f"(x{a_ratio:.2f}, 'no worse' needs <= x{1 + ROW_GROWTH:.1f}: "
                     f"{'yes' if ada_ok else 'no'}); dynamic (θ̂0) {_cm(d_first)} -> "
                     f"{_cm(d_last)} (x{d_ratio:.2f}, 'grows' needs > x{1 + ROW_GROWTH:.1f}: "
                     f"{'yes' if dyn_grows else 'no'}); last row adaptive/dynamic "
                     f"x{a_last / max(d_last, 1e-12):.3f}")
    # the advantage needs the fixed-θ̂ error to grow: without that there is nothing for
    # adaptation to win, whatever the adaptive controller does (not reproduced); partly:
    # the fixed-θ̂ error grows and the adaptive one grows too
    grows = all(g for g in grew)
    status = (REPRODUCED if min(verdicts) == 2 else PARTLY) if grows else NOT_REPRODUCED
    why = "" if grows else (
        " The fixed-θ̂ error does not grow: the mass enters eq. 1 through θ1, θ2 (times the "
        "accelerations) and θ3, θ5 (times the yaw rate), all about zero on a straight row "
        "at the working speed, so the emptying tank hardly moves the lateral error; that "
        "error comes from the drift, slip and RTK-GNSS errors, the same for both "
        "controllers (docs/comparison.md, 'Row crop'; tests/test_compare.py "
        "test_finding_9_explanation_*).")
    return Finding(9, ROWCROP_CLAIMS[9], status,
                   "lateral RMS per row (mean over seeds), first row -> last row: "
                   + "; ".join(parts) + "." + why)


def check_rowcrop_findings(rows: Sequence[Mapping[str, Any]],
                           names: Mapping[str, str]) -> list[Finding]:
    """Findings 7-9 (issue 10's bars) for the rows of the row-crop task; ``names`` as for
    :func:`check_findings`, with ``pure_pursuit``."""
    table = _Table(rows)
    return [finding_7(table, names), finding_8(table, names), finding_9(table, names)]


def check_task_findings(task: str, rows: Sequence[Mapping[str, Any]],
                        names: Mapping[str, str]) -> list[Finding]:
    """The findings that apply to ``task``: the row-crop task's bars for ``row_crop``,
    the paper's six (Fig. 8 on the figure eight) for any other task."""
    if task == "row_crop":
        return check_rowcrop_findings(rows, names)
    return check_findings(rows, names)
