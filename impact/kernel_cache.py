"""Where Numba keeps the compiled kernels: a directory keyed by the source of every file a
kernel can inline (design §8).

Numba's own cache checks only the file that defines a kernel. The pair kernels of sph/rates.py
inline the physics of sph/pair_terms.py and the kernels of sph/kernels.py, and the solvers call
impact/eos.py; an edit there would leave the cached kernel compiled from the old code, and a run
would give the old numbers without a word. So the packages that declare kernels (impact/, sph/,
reference_fem/) point Numba, before their kernels are declared, at one directory
`<root>/kernels-<hash of all three packages' sources>`: an edit to any of those files starts a
fresh directory (each kernel compiles again when first called), and the root keeps the newest
few. One key for the three, not one per package, so that the directory a kernel lands in does
not depend on which package was imported first. The root is $NUMBA_CACHE_DIR when set (bench's cold runs and sph/simd.py's empty cache
give their own), else `.numba-cache` beside the packages.
"""
from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

KEPT = 4        # keyed directories kept (the newest by use)
PACKAGES = ("impact", "sph", "reference_fem")
_ROOT_ENV = "NUMBA_CACHE_DIR"
_HERE = Path(__file__).resolve().parent
_keyed_here: Path | None = None     # this process's keyed directory, once computed


def source_key(package_dirs) -> str:
    """sha256 of every .py file in `package_dirs` (names and bytes), first 16 hex digits."""
    digest = hashlib.sha256()
    for folder in package_dirs:
        for path in sorted(Path(folder).glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def use_keyed_cache() -> Path:
    """Point numba.config.CACHE_DIR at the kernels' keyed directory (called by each package that
    declares kernels, before it declares them); returns it. The root is read from the
    environment, not from Numba's config, so a second call does not nest in the first's."""
    global _keyed_here
    import numba

    # impact/, sph/ and reference_fem/ each call this when imported: the sources are hashed once.
    if _keyed_here is not None and numba.config.CACHE_DIR == str(_keyed_here):
        return _keyed_here
    root = Path(os.environ.get(_ROOT_ENV) or _HERE.parent / ".numba-cache")
    if _is_keyed(root):
        root = root.parent      # set by this module in a parent process (below)
    keyed = root / f"kernels-{source_key(_HERE.parent / name for name in PACKAGES)}"
    _keyed_here = keyed
    if numba.config.CACHE_DIR == str(keyed):
        return keyed
    try:
        keyed.mkdir(parents=True, exist_ok=True)
        os.utime(keyed)
        _prune(root, keyed)
    except OSError:
        pass        # a read-only tree: Numba then compiles in memory, as it does when it cannot write
    # In the environment too: Numba re-reads its config from the environment when a NUMBA_
    # variable changes (the thread count), and a kernel declared after that would miss the key.
    os.environ[_ROOT_ENV] = numba.config.CACHE_DIR = str(keyed)
    return keyed


def _is_keyed(folder: Path) -> bool:
    return folder.name.startswith("kernels-") and len(folder.name) == 24 and all(
        ch in "0123456789abcdef" for ch in folder.name[8:])


def _prune(root: Path, current: Path) -> None:
    """Remove keyed directories beyond the KEPT newest (only names this module makes:
    `kernels-<16 hex digits>`)."""
    ours = [d for d in root.glob("kernels-*") if d.is_dir() and _is_keyed(d)]
    ours.sort(key=lambda d: d.stat().st_mtime, reverse=True)
    for old in ours[KEPT:]:
        if old != current:
            shutil.rmtree(old, ignore_errors=True)
