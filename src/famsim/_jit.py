"""The one switch between compiled and interpreted model code.

Every model function is written over floats and decorated with :func:`njit`. With the
environment variable ``FAMSIM_NOJIT=1`` the decorator returns the plain Python function,
which is what a debugger, a coverage run or a "plain Python" peer in a benchmark wants.

Compiled code is cached on disk, in a folder named after a hash of famsim's own source.
Numba's cache checks only the file a function is defined in; since famsim's small model
functions are inlined into the loops of other files, an edit to ``plant.py`` would
otherwise leave a stale loop in ``simulate.py``'s cache. ``FAMSIM_CACHE_DIR`` moves it.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

JIT_ENABLED: bool = os.environ.get("FAMSIM_NOJIT", "") not in ("1", "true", "yes")


def _source_digest() -> str:
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_folder() -> str:
    """Where this version of famsim keeps its compiled code."""
    base = os.environ.get("FAMSIM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "famsim",
        "numba",
    )
    return os.path.join(base, _source_digest())


def cache_is_warm() -> bool:
    """True when compiled code for this source is on disk (no compilation pause ahead)."""
    folder = Path(cache_folder())
    return not JIT_ENABLED or (folder.is_dir() and any(folder.rglob("*.nbi")))


KEPT_CACHE_VERSIONS = 8
"""Compiled caches of this many famsim versions stay on disk; older ones are removed when a
new version first compiles."""


def _prune_old_caches(current: str) -> None:
    base = Path(current).parent
    if Path(current).exists() or not base.is_dir():
        return
    versions = sorted(
        (p for p in base.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True
    )
    import shutil

    for stale in versions[KEPT_CACHE_VERSIONS - 1 :]:
        shutil.rmtree(stale, ignore_errors=True)


if JIT_ENABLED:
    import numba.core.config

    _prune_old_caches(cache_folder())
    numba.core.config.CACHE_DIR = cache_folder()


def njit(function: Callable[..., Any] | None = None, **options: Any) -> Any:
    """Compile ``function`` with numba unless disabled.

    Defaults: ``cache=True``; ``error_model="numpy"`` (a float division by zero gives inf
    or nan, which the runner reports, instead of a per-division check); ``inline="always"``
    (numba does not inline across separately compiled functions, and the model is many
    small ones; the loops that call them pass ``inline="never"``). Usable bare (``@njit``)
    or with options (``@njit(inline="never")``).
    """

    def decorate(inner: Callable[..., Any]) -> Any:
        if not JIT_ENABLED:
            return inner
        import numba

        settings = {"cache": True, "error_model": "numpy", "inline": "always"}
        settings.update(options)
        return numba.njit(**settings)(inner)

    if function is not None:
        return decorate(function)
    return decorate
