"""The compile cache: one folder per version of famsim's source, old ones pruned."""

import os

import pytest

from famsim import _jit


def _package_copy(tmp_path):
    """famsim's _jit.py alone in a package of its own, loaded from there: its digest is
    then over the files of that folder, which the test can change."""
    import importlib.util
    import shutil

    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    shutil.copy(_jit.__file__, package / "_jit.py")
    (package / "model.py").write_text("x = 1\n")
    (package / "sub" / "inner.py").write_text("y = 2\n")
    spec = importlib.util.spec_from_file_location("jit_copy", package / "_jit.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return package, module


def test_the_cache_folder_changes_with_any_byte_or_name_of_the_source_and_only_then(tmp_path, monkeypatch):
    monkeypatch.setenv("FAMSIM_CACHE_DIR", str(tmp_path / "cache"))
    # the copy must not point numba's cache (process-wide) at its folder when it loads
    monkeypatch.setenv("FAMSIM_NOJIT", "1")
    package, module = _package_copy(tmp_path)
    assert not module.JIT_ENABLED
    first = module.cache_folder()
    assert os.path.dirname(first) == str(tmp_path / "cache")
    assert module.cache_folder() == first  # stable while nothing changes
    (package / "sub" / "inner.py").write_text("y = 3\n")  # one byte, in a subfolder
    changed = module.cache_folder()
    assert changed != first
    (package / "sub" / "inner.py").write_text("y = 2\n")
    assert module.cache_folder() == first  # the same source, the same folder
    (package / "sub" / "inner.py").rename(package / "sub" / "other.py")  # a rename alone
    assert module.cache_folder() not in (first, changed)
    (package / "notes.txt").write_text("not source")  # only .py files count
    (package / "sub" / "other.py").rename(package / "sub" / "inner.py")
    assert module.cache_folder() == first


def test_a_new_version_prunes_all_but_the_newest_caches(tmp_path):
    for age in range(12):
        folder = tmp_path / f"version{age:02d}"
        folder.mkdir()
        os.utime(folder, (1e9 - age, 1e9 - age))  # version00 is the newest
    _jit._prune_old_caches(str(tmp_path / "new-version"))
    kept = sorted(p.name for p in tmp_path.iterdir())
    assert kept == [f"version{age:02d}" for age in range(_jit.KEPT_CACHE_VERSIONS - 1)]


def test_an_existing_version_prunes_nothing(tmp_path):
    for name in ("a", "b", "c"):
        (tmp_path / name).mkdir()
    _jit._prune_old_caches(str(tmp_path / "a"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "c"]


def _racing_saves(tmp_path) -> dict:
    """Two threads save two keys of one function's cache index at once: the first stops for
    up to 0.5 s between reading the index and writing it (where a second process's save would
    fall in), the second saves meanwhile. Returns what each key loads afterwards."""
    import threading

    from numba.core import caching

    tmp_path.mkdir()
    first_paused, second_done = threading.Event(), threading.Event()
    stock_save_index = caching.IndexDataCacheFile._save_index

    def save_index(self, overloads):  # noqa: ANN001, ANN202
        if threading.current_thread().name == "first":
            first_paused.set()
            second_done.wait(timeout=0.5)  # with the lock, the second cannot finish meanwhile
        return stock_save_index(self, overloads)

    def cache_file():
        return caching.IndexDataCacheFile(str(tmp_path), "model.f-1", ("stamp", 1))

    def first():
        cache_file().save(("signature a",), ("code for a",))

    def second():
        first_paused.wait(timeout=5.0)
        cache_file().save(("signature b",), ("code for b",))
        second_done.set()

    caching.IndexDataCacheFile._save_index = save_index
    try:
        threads = [
            threading.Thread(target=first, name="first"),
            threading.Thread(target=second, name="second"),
        ]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=10.0)
    finally:
        caching.IndexDataCacheFile._save_index = stock_save_index
    return {key: cache_file().load((key,)) for key in ("signature a", "signature b")}


def test_two_saves_at_once_keep_both_signatures_with_their_own_code(tmp_path):
    pytest = __import__("pytest")
    if not _jit.JIT_ENABLED or not _jit.install_cache_lock():
        pytest.skip("numba's cache lock needs numba and fcntl")
    loaded = _racing_saves(tmp_path / "locked")
    assert loaded == {"signature a": ("code for a",), "signature b": ("code for b",)}
    # numba's own, unlocked cache file loses the second signature in the same interleaving (so
    # this test shows the lock, not the timing)
    _jit.uninstall_cache_lock()
    try:
        unlocked = _racing_saves(tmp_path / "unlocked")
    finally:
        _jit.install_cache_lock()
    assert unlocked != loaded


def test_a_private_jit_option_this_numba_does_not_know_is_dropped(monkeypatch):
    """famsim.lanes compiles its passes with numba's private ``_nrt=False``; a numba without
    that option compiles them with reference counting instead of failing."""
    import numpy as np

    if not _jit.JIT_ENABLED:
        pytest.skip("FAMSIM_NOJIT: nothing is compiled")
    assert _jit._numba_knows("_nrt")  # this numba reads it: the lanes use it
    monkeypatch.setattr(_jit, "_numba_knows", lambda option: False)

    def total(values):
        result = 0.0
        for value in values:
            result += value
        return result

    compiled = _jit.njit(total, _nrt=False, cache=False)
    assert compiled(np.arange(4.0)) == 6.0
    assert "_nrt" not in compiled.targetoptions
