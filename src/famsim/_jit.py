"""The one switch between compiled and interpreted model code.

Every model function is written over floats and decorated with :func:`njit`. With the
environment variable ``FAMSIM_NOJIT=1`` the decorator returns the plain Python function,
which is what a debugger, a coverage run or a "plain Python" peer in a benchmark wants.

Compiled code is cached on disk, in a folder named after a hash of famsim's own source.
Numba's cache checks only the file a function is defined in; since famsim's small model
functions are inlined into the loops of other files, an edit to ``plant.py`` would
otherwise leave a stale loop in ``simulate.py``'s cache. ``FAMSIM_CACHE_DIR`` moves it.

On import, :func:`install_fast_inliner` makes numba's inlining of the model functions
cheaper to compile (the same compiled code); ``FAMSIM_STOCK_INLINER=1`` keeps numba's own.
:func:`install_cache_lock` serialises numba's cache writes across processes (``famsim
warmup`` and ``famsim reproduce`` compile in several at once).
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


_STOCK_INLINER: dict[str, Any] = {}
_CALLEE_IR: dict[tuple, Any] = {}

_PER_BLOCK_COPY = """        kernel_copy.blocks = {}
        for block_label, block in the_ir.blocks.items():
            new_block = copy.deepcopy(the_ir.blocks[block_label])
            kernel_copy.blocks[block_label] = new_block
        return kernel_copy"""
_ONE_COPY = """        kernel_copy.blocks = copy.deepcopy(the_ir.blocks)
        return kernel_copy"""
_SECOND_COPY = ("    callee_ir = copy_ir(callee_ir)\n", "    callee_ir_original = copy_ir(callee_ir)\n")
_NO_SECOND_COPY = (
    "    callee_ir_given = callee_ir\n    callee_ir = copy_ir(callee_ir)\n",
    "    callee_ir_original = callee_ir_given\n",
)


def install_fast_inliner() -> bool:
    """Make numba's ``inline="always"`` cheaper to compile, without changing what it compiles.

    famsim's model is many small functions inlined into a few loops, and most of a cold
    compilation went to numba's inliner (``InlineWorker``), for two reasons, both fixed here:

    - every call site ran numba's whole front end (bytecode to IR, and the inlining of
      everything the callee calls, recursively) on the callee again: here each function's
      front-end IR is kept and reused (``inline_ir`` copies it before it changes anything);
    - the callee's IR was copied block by block, each ``copy.deepcopy`` copying the scope
      again with all its variables (blocks x variables: quadratic in the size of an
      inlined function): here the blocks are copied in one ``deepcopy``, sharing one scope as
      the original's blocks do; and the second copy ``inline_ir`` makes, "an unmutated copy"
      it returns and every caller in numba discards, is the IR it was given (which it
      never changes) instead.

    The IR each call site receives is the same as before, so the compiled code is the same
    (tests/test_jit_inline.py compares the LLVM IR of both). The second fix rewrites numba's own
    ``InlineWorker.inline_ir`` source in two places; when that source is not exactly as
    expected (another numba version) it is left alone. Returns whether both are installed.
    """
    if _STOCK_INLINER:
        return True
    import copy
    import inspect
    import textwrap

    from numba.core import bytecode, inline_closurecall

    worker = inline_closurecall.InlineWorker
    try:
        source = textwrap.dedent(inspect.getsource(worker.inline_ir))
    except (OSError, TypeError):
        return False
    edits = ((_PER_BLOCK_COPY, _ONE_COPY), *zip(_SECOND_COPY, _NO_SECOND_COPY))
    if any(source.count(old) != 1 for old, _ in edits):
        return False
    for old, new in edits:
        source = source.replace(old, new)
    namespace: dict[str, Any] = {}
    exec(  # noqa: S102 - numba's own function, its two copies changed (see above)
        compile(source, "<numba InlineWorker.inline_ir, famsim._jit>", "exec"),
        {**inline_closurecall.__dict__, "copy": copy},
        namespace,
    )
    stock_inline_function = worker.inline_function

    def inline_function(self, caller_ir, block, i, function, arg_typs=None):  # noqa: ANN001, ANN202
        if self.locals:  # a caller's `locals=` types reach the callee's front end: not shared
            return stock_inline_function(self, caller_ir, block, i, function, arg_typs)
        key = (function, self.pipeline, bool(getattr(self.flags.auto_parallel, "enabled", False)))
        kept = _CALLEE_IR.get(key)
        if kept is None:
            callee_ir = _CALLEE_IR[key] = self.run_untyped_passes(function)
        else:
            self.flags.enable_ssa = False  # what run_untyped_passes leaves the caller's flags at
            # a fresh identity, so that this call site's inlined variables get their own
            # prefix, as a fresh front end gives them
            callee_ir = copy.copy(kept)
            callee_ir.func_id = bytecode.FunctionIdentity.from_function(function)
        return self.inline_ir(
            caller_ir, block, i, callee_ir, function.__code__.co_freevars, arg_typs=arg_typs
        )

    _STOCK_INLINER.update(inline_ir=worker.inline_ir, inline_function=stock_inline_function)
    worker.inline_ir = namespace["inline_ir"]
    worker.inline_function = inline_function
    return True


def uninstall_fast_inliner() -> None:
    """numba's own inliner again (for the test that compares the two)."""
    if not _STOCK_INLINER:
        return
    from numba.core import inline_closurecall

    inline_closurecall.InlineWorker.inline_ir = _STOCK_INLINER.pop("inline_ir")
    inline_closurecall.InlineWorker.inline_function = _STOCK_INLINER.pop("inline_function")
    _CALLEE_IR.clear()


_STOCK_CACHE_FILE: dict[str, Callable[..., Any]] = {}


def install_cache_lock() -> bool:
    """Hold a file lock around each of numba's cache-index reads and writes (POSIX only).

    numba's ``IndexDataCacheFile.save`` reads a function's index, picks the first free data
    file number, writes the index, then the data, with no lock. Two processes compiling two
    signatures of one function at once (the warm-up's and the reproduction's side processes
    share a cache folder) can both pick number 1; whichever data file is written last then
    sits under the other's index entry, and numba loads it for the wrong signature without
    checking. With an exclusive ``flock`` over the save and a shared one over the load (a
    lock file beside each index), each save sees the index the previous one wrote. Returns
    whether the lock is installed (not where ``fcntl`` is missing, as on Windows)."""
    try:
        import fcntl
    except ImportError:
        return False
    from numba.core import caching

    if _STOCK_CACHE_FILE:
        return True
    cache_file = caching.IndexDataCacheFile
    stock_save, stock_load = cache_file.save, cache_file.load

    def locked(method: Callable[..., Any], mode: int) -> Callable[..., Any]:
        def run(self, key, *data):  # noqa: ANN001, ANN202 - numba's cache file, key and payload
            try:
                lock = open(self._index_path + ".lock", "ab")  # noqa: SIM115 - held over the call
            except OSError:  # a read-only cache folder: numba's own behaviour, unlocked
                return method(self, key, *data)
            with lock:
                fcntl.flock(lock.fileno(), mode)
                return method(self, key, *data)  # closing the file releases the lock

        return run

    _STOCK_CACHE_FILE.update(save=stock_save, load=stock_load)
    cache_file.save = locked(stock_save, fcntl.LOCK_EX)
    cache_file.load = locked(stock_load, fcntl.LOCK_SH)
    return True


def uninstall_cache_lock() -> None:
    """numba's unlocked cache file again (for the test that shows the race)."""
    if not _STOCK_CACHE_FILE:
        return
    from numba.core import caching

    caching.IndexDataCacheFile.save = _STOCK_CACHE_FILE.pop("save")
    caching.IndexDataCacheFile.load = _STOCK_CACHE_FILE.pop("load")


if JIT_ENABLED:
    import numba.core.config

    install_cache_lock()

    _prune_old_caches(cache_folder())
    numba.core.config.CACHE_DIR = cache_folder()
    if os.environ.get("FAMSIM_STOCK_INLINER", "") not in ("1", "true", "yes"):
        install_fast_inliner()


def _numba_knows(option: str) -> bool:
    """Whether this numba's CPU target reads the jit option ``option`` (a private one, such
    as ``_nrt``, may go in a release: numba refuses unknown options when it compiles)."""
    try:
        from numba.core.options import DefaultOptions
    except ImportError:
        return False
    return hasattr(DefaultOptions, option)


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
        if "_nrt" in settings and not _numba_knows("_nrt"):
            del settings["_nrt"]  # a private option (famsim.lanes): without it, the same code with refcounts
        return numba.njit(**settings)(inner)

    if function is not None:
        return decorate(function)
    return decorate
