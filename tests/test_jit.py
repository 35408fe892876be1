"""The compile cache: one folder per version of famsim's source, old ones pruned."""

import os

from famsim import _jit


def test_cache_folder_is_named_after_the_source():
    assert os.path.basename(_jit.cache_folder()) == _jit._source_digest()
    assert len(_jit._source_digest()) == 16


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
