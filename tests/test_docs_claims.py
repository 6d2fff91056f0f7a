"""What the docs state that a test can check (issue 20, section 2): no count a command
prints is hard-coded, the Layout section names every module and folder, the shipped
agents' training times are their model cards', a comment that lists baseline names lists
them all, every compute timing's section names the machine, its load and the command,
and phrases found wrong before stay out. README.md and every page under docs/."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
FOLDERS = ["rowbot_env", "baselines", "agents", "scripts"]
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def prose(path: Path) -> str:
    """The page without its fenced code blocks."""
    return FENCE.sub("", path.read_text())


def sections(path: Path) -> list[tuple[str, str]]:
    """``(heading, text)`` of each section of the page's prose (split at every heading)."""
    parts = re.split(r"\n(?=#{1,6} )", "\n" + prose(path))
    return [(p.strip().splitlines()[0].lstrip("# ").strip() if p.strip() else "", p)
            for p in parts if p.strip()]


@pytest.mark.parametrize("path", PAGES, ids=lambda p: p.name)
def test_no_page_hard_codes_the_test_count(path):
    # "648 tests", "851 this session": `python -m pytest --collect-only -q | tail -1` prints it
    text = path.read_text()
    found = re.findall(r"(?<![/\d])\d[\d,]*\s+(?:tests|passed|failed|collected)\b|"
                       r"counts the tests: \d+", text)
    assert not found, f"{path.name} states a test count {found}: the test command prints it"


def layout_block() -> str:
    text = (ROOT / "docs" / "development.md").read_text()
    section = text[text.index("## Layout"):]
    match = FENCE.search(section)
    assert match, "docs/development.md's Layout section has no code block"
    return match.group(0)


def test_the_layout_section_names_every_module_and_folder():
    block = layout_block()
    missing = []
    for folder in FOLDERS:
        root = ROOT / folder
        for path in sorted(root.rglob("*.py")):
            if path.name != "__init__.py" and not re.search(rf"\b{re.escape(path.stem)}\b",
                                                             block):
                missing.append(str(path.relative_to(ROOT)))
        for sub in sorted(p for p in root.rglob("*") if p.is_dir()):
            if sub.name != "__pycache__" and f"{sub.name}/" not in block:
                missing.append(f"{sub.relative_to(ROOT)}/")
    assert not missing, f"docs/development.md, Layout, does not name {missing}"


def test_the_training_table_is_the_model_cards():
    """docs/learned_agents.md's table of the shipped agents: the steps trained and the wall
    (and CPU) times are those each card records."""
    text = (ROOT / "docs" / "learned_agents.md").read_text()
    rows = re.findall(r"^\| `(\w+)` \|[^\n]*\| ([\d.]+[kM]) \| (\d+) s(?: \((\d+) s CPU\))? \|$",
                      text, re.M)
    cards = sorted((ROOT / "agents" / "pretrained").glob("*.json"))
    assert cards and {r[0] for r in rows} == {c.stem for c in cards}, (
        f"the table names {sorted(r[0] for r in rows)}, the cards are "
        f"{sorted(c.stem for c in cards)}")
    for name, steps, wall, cpu in rows:
        training = json.loads((ROOT / "agents" / "pretrained" / f"{name}.json").read_text())[
            "training"]
        scale = {"k": 1e3, "M": 1e6}[steps[-1]]
        # the table rounds to two or three digits (401,408 steps: "400k")
        assert abs(float(steps[:-1]) * scale / training["timesteps"] - 1) < 0.01, (
            f"{name}: {steps} steps in the table, {training['timesteps']} trained on the card")
        assert abs(int(wall) - training["wall_seconds"]) <= 0.5, (
            f"{name}: {wall} s wall in the table, {training['wall_seconds']} s on the card")
        cpus = [r.get("cpu_seconds") for r in training.get("runs", [])]
        if cpu:
            assert None not in cpus and abs(int(cpu) - sum(cpus)) <= 0.5, (
                f"{name}: {cpu} s CPU in the table, {cpus} on the card")
        else:
            assert None in cpus or not cpus, f"{name}: the card has CPU time {cpus}; say it"


def test_a_comment_that_lists_baselines_lists_them_all():
    pytest.importorskip("rowbot_baselines")
    import rowbot_baselines

    names = set(rowbot_baselines.CONTROLLERS)
    for path in PAGES:
        for block in FENCE.findall(path.read_text()):
            for comment in re.findall(r"#[^\n]*", block):
                listed = set(re.findall(r"\"(\w+)\"", comment)) & names
                if len(listed) >= 2:
                    assert listed == names, (
                        f"{path.name}: the comment {comment!r} lists {sorted(listed)} of the "
                        f"baselines, without {sorted(names - listed)}")


TIMING = re.compile(r"\b\d+(?:\.\d+)?\s?(?:µs|ms|s|min)\b(?![²/])")
"""A duration (simulated durations are also matched; COMPUTE tells the two apart)."""
COMPUTE = re.compile(r"\b(?:wall|CPU|took|takes|steps/s|env-steps|per step|median step|"
                     r"compile|timed)\b", re.I)
MACHINE = re.compile(r"Xeon|EPYC|CPU model")
LOAD = re.compile(r"\bload\b|quiet|nothing else running", re.I)
COMMAND = re.compile(r"`[^`]*(?:rowbot-|python|pytest|/usr/bin/time|timeit|perf_counter)[^`]*`")
KNOWN_GAPS = {("throughput.md", "What was chosen, and why"), ("throughput.md", "Which to use")}
"""Sections with compute timings that name no machine or load yet (issue 20, left to the
page's owner). The test fails once one is fixed, so that this list only shrinks."""


def test_every_compute_timing_names_the_machine_the_load_and_the_command():
    gaps = set()
    for path in PAGES:
        for heading, text in sections(path):
            if TIMING.search(text) and COMPUTE.search(text):
                missing = [what for what, pattern in (("machine", MACHINE), ("load", LOAD),
                                                      ("command", COMMAND))
                           if not pattern.search(text)]
                if missing:
                    gaps.add((path.name, heading, tuple(missing)))
    unexpected = {g for g in gaps if g[:2] not in KNOWN_GAPS}
    assert not unexpected, (
        "a section gives a compute timing without naming " + "; ".join(
            f"{name} '{heading}': {', '.join(missing)}" for name, heading, missing in
            sorted(unexpected)) + " (lscpu | grep 'Model name', uptime, the command)")
    fixed = KNOWN_GAPS - {g[:2] for g in gaps}
    assert not fixed, f"{sorted(fixed)} now name all three: remove them from KNOWN_GAPS"


@pytest.mark.parametrize("phrase,why", [
    (r"\bC traced\b|\bruns as C\b", "the batched step is Numba-compiled Python, not C"),
    (r"this kind of machine", "means nothing to a reader on another machine"),
    (r"this session|previous session", "a reader has no session: name the machine"),
    (r"leave the field in the first U-turn",
     "the direct row-crop agents' runs end by max_error with h inside the field"),
    (r"misses at the row ends", "the field figure's kinematic panel misses no weed"),
])
def test_statements_found_wrong_stay_out(phrase, why):
    for path in PAGES:
        if path.name == "throughput.md" and "session" in phrase:
            continue  # KNOWN_GAPS: its measurements are dated by session, left to its owner
        found = re.findall(phrase, path.read_text())
        assert not found, f"{path.name} says {found[0]!r}: {why}"


def test_the_field_figure_s_kinematic_panel_misses_one_weed():
    """docs/study.md: the field figure (seed 0 of each controller, the study's row crop
    on -v1) shows the kinematic controller's wide turns and one missed weed (none on -v0)."""
    pytest.importorskip("stable_baselines3")
    import rowbot_baselines
    from rowbot_agents.evaluation import run_episode

    text = " ".join((ROOT / "docs" / "study.md").read_text().split())
    assert ("on -v1 the kinematic controller misses one weed on seed 0; on -v0 it missed "
            "none") in text
    for task, missed in (("row_crop_v1", 1), ("row_crop", 0)):
        record = run_episode(lambda env: rowbot_baselines.make("kinematic", env), task,
                             seed=0, dynamics="slow")
        treated = record.task_data["weeds_treated"]
        assert treated.size > 0 and (~treated).sum() == missed, task
