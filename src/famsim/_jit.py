"""The one switch between compiled and interpreted model code.

Every model function is written over floats and decorated with :func:`njit`. With the
environment variable ``FAMSIM_NOJIT=1`` the decorator returns the plain Python function,
which is what a debugger, a coverage run or a "plain Python" peer in a benchmark wants.
"""

from __future__ import annotations

import os
from typing import Any, Callable

JIT_ENABLED: bool = os.environ.get("FAMSIM_NOJIT", "") not in ("1", "true", "yes")


def njit(function: Callable[..., Any] | None = None, **options: Any) -> Any:
    """Compile ``function`` with numba (``cache=True``, ``fastmath=False``) unless disabled.

    Usable bare (``@njit``) or with numba options (``@njit(inline="always")``).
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
