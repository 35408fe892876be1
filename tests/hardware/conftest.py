"""Fixtures of the stand tests (the helpers are in standkit.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from standkit import short_experiment


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return short_experiment(tmp_path_factory.mktemp("stand"))
