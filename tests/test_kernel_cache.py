"""Numba's cache keyed by the kernels' sources (impact/kernel_cache.py, design §8): Numba checks
only a kernel's own file, so an edit to a file it inlines (sph/pair_terms.py, sph/kernels.py)
must still reach the next run."""
from __future__ import annotations

import os
import time
from pathlib import Path

import numba

import sph.rates
from impact import kernel_cache


def test_the_key_follows_every_byte_of_every_source(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    first = kernel_cache.source_key([tmp_path])
    assert kernel_cache.source_key([tmp_path]) == first           # the same sources, the same key
    (tmp_path / "b.py").write_text("y = 3\n")
    assert kernel_cache.source_key([tmp_path]) != first           # one byte of an inlined file


def test_the_kernels_are_cached_under_the_key_of_all_three_packages():
    root = Path(kernel_cache.__file__).resolve().parents[1]
    key = kernel_cache.source_key(root / name for name in kernel_cache.PACKAGES)
    assert Path(numba.config.CACHE_DIR).name == f"kernels-{key}"
    assert os.environ["NUMBA_CACHE_DIR"] == numba.config.CACHE_DIR   # what a re-read of the config finds
    # The pair kernel's own cache locator points there (chosen when the kernel was declared).
    assert Path(sph.rates.momentum_rate._cache._cache_path).is_relative_to(numba.config.CACHE_DIR)


def test_pruning_keeps_the_newest_and_touches_only_its_own_directories(tmp_path):
    made = []
    for k in range(kernel_cache.KEPT + 2):
        d = tmp_path / f"kernels-{k:016x}"
        d.mkdir()
        os.utime(d, (time.time() - 100 + k, time.time() - 100 + k))
        made.append(d)
    mine = tmp_path / "kernels-notes"        # a name this module never makes
    mine.mkdir()
    kernel_cache._prune(tmp_path, made[-1])
    assert [d.exists() for d in made] == [False, False] + [True] * kernel_cache.KEPT
    assert mine.exists()
