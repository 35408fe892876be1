"""Shared fixtures: presets by name, as typed parameters and as parameter vectors."""

from __future__ import annotations

import dataclasses

import pytest

from famsim.config import load_plant, preset_names

PRESETS = preset_names()


@pytest.fixture(params=PRESETS)
def any_preset(request):
    """Each built-in preset in turn, as PlantParameters."""
    return load_plant(request.param)


def with_changes(plant, **sections):
    """A copy of ``plant`` with fields of its sections replaced: with_changes(p, fluid={...})."""
    changes = {
        name: dataclasses.replace(getattr(plant, name), **fields)
        for name, fields in sections.items()
        if name not in ("dead_volume",)
    }
    if "dead_volume" in sections:
        changes["dead_volume"] = sections["dead_volume"]
    return dataclasses.replace(plant, **changes)


def count_lane_batches(monkeypatch) -> list[int]:  # noqa: ANN001 - pytest's monkeypatch
    """The size of every batch ``famsim.lanes.run_batch`` runs from now on, appended as it
    runs: that runs did go in lanes (a refused run goes singly, its own reference)."""
    from famsim import lanes

    sizes: list[int] = []
    run_batch = lanes.run_batch

    def counting(runs, *arguments):  # noqa: ANN001, ANN002, ANN202
        sizes.append(len(runs))
        return run_batch(runs, *arguments)

    monkeypatch.setattr(lanes, "run_batch", counting)
    return sizes


def wait_for_file(path: str) -> None:
    """Until ``path`` exists (another process's mark), at most 20 s; an AssertionError then."""
    import os
    import time

    for _ in range(2000):
        if os.path.exists(path):
            return
        time.sleep(0.01)
    raise AssertionError(f"{path} never appeared")
