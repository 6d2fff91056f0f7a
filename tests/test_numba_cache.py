"""The compiled loops' on-disk cache (rowbot_env.simulation.numba_cache): a second
process loads the row-crop step from it, and an edit of any source it is made of
(not only the defining file) changes its stamp."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

from rowbot_env.simulation import numba_cache

PROBE = """
import gymnasium as gym
import rowbot_env
env = gym.make("RowBot/RowCrop-v0")
env.reset(seed=0)
env.step(env.action_space.sample() * 0)
from rowbot_env.tasks.row_crop import row_crop_kernels as K
stats = K.step_packed.stats
print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
"""


def _hits_misses() -> tuple[int, int]:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         check=True, timeout=600).stdout.split()
    return int(out[-2]), int(out[-1])


def test_a_second_process_loads_the_generated_step_from_the_cache():
    _hits_misses()  # compiles (or loads) and writes the cache
    hits, misses = _hits_misses()
    assert (hits, misses) == (1, 0)


def test_the_stamp_covers_every_source_of_the_loops(tmp_path, monkeypatch):
    root = tmp_path / "rowbot_env"
    for folder in numba_cache.SOURCE_DIRS:
        shutil.copytree(numba_cache.PACKAGE_ROOT / folder, root / folder,
                        ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(numba_cache, "PACKAGE_ROOT", root)
    numba_cache.source_stamp.cache_clear()
    try:
        before = numba_cache.source_stamp()
        assert before == numba_cache.source_stamp()
        # a formula the row-crop loops inline lives in another file than theirs
        with (root / "simulation" / "dynamics.py").open("a") as fh:
            fh.write("\n# an edit\n")
        numba_cache.source_stamp.cache_clear()
        assert numba_cache.source_stamp() != before
    finally:
        numba_cache.source_stamp.cache_clear()


def test_njit_refuses_a_cache_option():
    with pytest.raises(TypeError, match="cache=True"):
        numba_cache.njit(cache=True)
