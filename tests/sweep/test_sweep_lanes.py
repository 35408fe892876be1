"""A sweep's runs in lanes (famsim.lanes) give the single runs' rows, to the last bit."""

from __future__ import annotations

from pathlib import Path

from famsim import lanes
from famsim.sweep import execute as sweep_execute
from famsim.sweep import load_sweep
from famsim.sweep.execute import execute, execute_lanes, expand, lane_batches, make_context

HERE = Path(__file__).parent


def test_rows_of_runs_in_lanes_are_the_single_runs_rows(monkeypatch):  # noqa: ANN001
    """The small sweep's first 24 runs (two laws, the model-based SMC among them, a fault
    scenario that runs alone, a gain grid point): every row equal to ``execute``'s, with the
    fault-free runs of each law batched (counted through ``famsim.lanes.run_batch``)."""
    spec = load_sweep(HERE / "small_sweep.toml")
    context = make_context(spec, {law.name: law.tuning_start for law in spec.laws})
    cases = expand(spec)[:24]
    batched = []
    run_batch = lanes.run_batch

    def counting(runs, *arguments):  # noqa: ANN001, ANN002, ANN202
        batched.append(len(runs))
        return run_batch(runs, *arguments)

    monkeypatch.setattr(lanes, "run_batch", counting)
    in_lanes = execute_lanes(context, cases, width=4)
    single = [execute(context, case) for case in cases]
    assert in_lanes == single
    faulty = sum(1 for case in cases if context.scenarios[case.scenario])
    assert 0 < faulty < len(cases)
    assert sum(batched) == len(cases) - faulty  # every fault-free run in a batch
    assert max(batched) == 4  # width respected
    assert all(row["status"] == "success" for row in in_lanes)


def test_lane_batches_share_law_and_scenario_and_cover_every_case():
    spec = load_sweep(HERE / "small_sweep.toml")
    context = make_context(spec, {law.name: law.tuning_start for law in spec.laws})
    cases = expand(spec)
    batches = lane_batches(context, cases, 5)
    assert sorted(case.run_id for batch in batches for case in batch) == [case.run_id for case in cases]
    for batch in batches:
        assert 1 <= len(batch) <= 5
        assert len({(case.law, case.scenario) for case in batch}) == 1
        assert [case.run_id for case in batch] == sorted(case.run_id for case in batch)
    assert sweep_execute.LANE_WIDTH >= 2  # sweeps run in lanes by default
