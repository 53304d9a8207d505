"""Where a record's numbers come from: the package's own version (and its commit, only in its
own checkout) and the versions of Python and the numerical libraries (design §3)."""
from __future__ import annotations

import functools
import subprocess
from pathlib import Path


# The libraries a record's numbers depend on, kept in every summary ("versions").
RECORDED_LIBRARIES = ("numpy", "numba", "scipy", "scikit-fem", "pint")


def installed_version(lib: str) -> str | None:
    """The installed version of the distribution `lib`, or None when it is not installed."""
    import importlib.metadata

    try:
        return importlib.metadata.version(lib)
    except importlib.metadata.PackageNotFoundError:
        return None


def library_versions() -> dict:
    """{"python": ..., "numpy": ..., ...}: the interpreter and the numerical libraries that
    produce a record, as installed ("absent" for one that is not)."""
    import platform

    return {"python": platform.python_version(),
            **{lib: installed_version(lib) or "absent" for lib in RECORDED_LIBRARIES}}


def _package_checkout(root: Path) -> bool:
    """True when `root` (the folder holding impact/) is this project's own checkout: a git
    work tree's top whose pyproject.toml names the project jetbench. A venv or a wheel inside
    some other repository is not."""
    try:
        top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=root, capture_output=True, text=True,
                             timeout=10)
    except (OSError, subprocess.SubprocessError):
        return False
    if top.returncode != 0 or Path(top.stdout.strip()).resolve() != root:
        return False
    try:
        import tomllib
        project = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8")).get("project", {})
    except (OSError, ValueError):
        return False
    return project.get("name") == "jetbench"




@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """The package's version from its own metadata (pyproject.toml, as installed), and, only
    when the package's files are its own git checkout, "+g" and the commit, "-dirty" when a
    tracked file outside reports/ differs from it (the committed report is regenerated in
    place, and is not code): "0.1.0+g77b7e2d" in the checkout, "0.1.0" from a wheel."""
    version = installed_version("jetbench") or "unknown"
    root = Path(__file__).resolve().parent.parent
    if not _package_checkout(root):
        return version
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                             timeout=10)
        if out.returncode != 0 or not out.stdout.strip():
            return version
        changed = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", ".", ":(exclude)reports"], cwd=root,
                                 capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}+g{out.stdout.strip()}" + ("-dirty" if changed.returncode == 1 else "")
