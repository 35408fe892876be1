"""A sweep's runs in lanes (famsim.lanes) give the single runs' rows, to the last bit."""

from __future__ import annotations

from pathlib import Path

from conftest import count_lane_batches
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
    batched = count_lane_batches(monkeypatch)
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


def test_runs_that_cannot_be_lanes_go_a_run_a_batch():
    """A faulted scenario's runs never fit the lanes: batching them would leave a thread idle."""
    spec = load_sweep(HERE / "small_sweep.toml")
    context = make_context(spec, {law.name: law.tuning_start for law in spec.laws})
    batches = lane_batches(context, expand(spec), 5)
    faulted = [batch for batch in batches if context.scenarios[batch[0].scenario]]
    nominal = [batch for batch in batches if not context.scenarios[batch[0].scenario]]
    assert faulted and all(len(batch) == 1 for batch in faulted)
    assert nominal and max(len(batch) for batch in nominal) == 5


def test_an_interrupted_sweep_records_every_run_that_finished(monkeypatch):  # noqa: ANN001
    """Ctrl-C (here: the journal's callback interrupted on the first row) while batches run:
    every row a job computed reaches the journal before the interruption goes on."""
    import pytest

    spec = load_sweep(HERE / "small_sweep.toml")
    context = make_context(spec, {law.name: law.tuning_start for law in spec.laws})
    cases = expand(spec)
    computed = []
    original = sweep_execute.execute_lanes

    def counting(context, batch, width=None):  # noqa: ANN001, ANN202
        rows = original(context, batch, width)
        computed.extend(row["run_id"] for row in rows)
        return rows

    monkeypatch.setattr(sweep_execute, "execute_lanes", counting)
    recorded = []

    def on_row(row):  # noqa: ANN001, ANN202
        if not recorded and not getattr(on_row, "interrupted", False):
            on_row.interrupted = True
            raise KeyboardInterrupt
        recorded.append(row["run_id"])

    with pytest.raises(KeyboardInterrupt):
        sweep_execute.run_local(context, cases, 2, on_row, width=8)
    assert len(computed) > 8  # more than one batch had run: the interruption came mid-sweep
    assert len(computed) < len(cases)  # and jobs not started were cancelled
    assert sorted(recorded) == sorted(computed)


def test_a_batch_of_long_runs_gets_fewer_lanes(monkeypatch):  # noqa: ANN001
    """The lanes' records are bounded (LANE_RECORD_BYTES): at room for 3 runs' records, a
    width of 8 runs in batches of 3, with the same rows."""
    from famsim.closed_loop import RECORD_COLUMNS

    spec = load_sweep(HERE / "small_sweep.toml")
    context = make_context(spec, {law.name: law.tuning_start for law in spec.laws})
    cases = [case for case in expand(spec) if not context.scenarios[case.scenario]][:8]
    samples = sweep_execute._lane_ready(context, cases[0])[2]
    assert samples > 0
    monkeypatch.setattr(sweep_execute, "LANE_RECORD_BYTES", 3 * (samples + 1) * RECORD_COLUMNS * 8)
    batched = count_lane_batches(monkeypatch)
    assert execute_lanes(context, cases, width=8) == [execute(context, case) for case in cases]
    assert max(batched) == 3
