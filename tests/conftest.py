"""Shared test settings.

``rowbot-compare`` runs a study in as many processes as the machine has usable CPUs
unless ``--workers`` says otherwise. In-process tests call ``compare.main`` many times
on a handful of runs and monkeypatch modules that a spawned worker would not see, so
here its default is one process (this one); the tests of ``--workers`` name it, and
``tests/test_study_speed.py`` checks the default itself (``compare.usable_cpus``)."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _compare_in_this_process(monkeypatch):
    try:
        from rowbot_scripts import compare
    except ModuleNotFoundError:  # the scripts are not installed: nothing to set
        return
    monkeypatch.setattr(compare, "default_workers", lambda: 1)
