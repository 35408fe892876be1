"""Faults in sweeps: per scenario, which runs stayed in the safe range and, for the others,
when and why they left it; commands stay finite and saturated under every fault."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from famsim.sweep import load_sweep, run_sweep
from famsim.sweep.execute import expand, make_context, simulate_case

HERE = Path(__file__).parent

SPEC = """
[sweep]
name = "fault-sweep"
experiment = "stand.toml"
trajectory = "move"
laws = ["smc", "qsmc"]
gains = "tuned"
samples = 2
seed = 3

[[vary]]
field = "plant.tube.stiffness"
relative = 0.2

[safe]
min_contraction = "3 mm"

[[scenarios]]
name = "load step"
faults = [{ kind = "load-step", start = "0.5 s", magnitude = "2 kN" }]

[[scenarios]]
name = "supply drop"
faults = [{ kind = "supply-drop", start = "0.5 s", magnitude = 0.05 }]

[[scenarios]]
name = "position stuck"
faults = [{ kind = "stuck-sensor", sensor = "position", start = "0.5 s", duration = "0.5 s" }]

[[scenarios]]
name = "noisy pressure"
faults = [{ kind = "noise-burst", sensor = "pressure", start = "0.2 s", duration = "1 s", magnitude = "30 kPa" }]

[[scenarios]]
name = "glitch and slow valve"
faults = [{ kind = "encoder-glitch", start = "0.3 s", duration = "20 ms", magnitude = "2 mm" },
          { kind = "slow-valve", start = "0.3 s", magnitude = "5 Hz" }]
"""


@pytest.fixture(scope="module")
def swept(tmp_path_factory):  # noqa: ANN001, ANN201
    folder = tmp_path_factory.mktemp("faults")
    shutil.copy(HERE / "stand.toml", folder / "stand.toml")
    (folder / "sweep.toml").write_text(SPEC)
    spec = load_sweep(folder / "sweep.toml")
    return spec, run_sweep(spec, folder / "out", progress=False, figures=False)


def _group(outcome, law: str, scenario: str) -> dict:  # noqa: ANN001
    return next(g for g in outcome.summary["groups"] if g["law"] == law and g["scenario"] == scenario)


def test_a_load_step_takes_every_run_out_of_the_safe_range_and_says_when(swept):  # noqa: ANN001
    spec, outcome = swept
    context = make_context(spec, outcome.gains)
    cases = expand(spec)
    for law in ("smc", "qsmc"):
        assert _group(outcome, law, "nominal")["safe"] == spec.samples
        stepped = _group(outcome, law, "load step")
        assert stepped["safe"] == 0 and len(stepped["excursions"]) == spec.samples
        for excursion in stepped["excursions"]:
            assert (
                excursion["quantity"] == "contraction"
                and "below the stroke limit 3 mm" in excursion["reason"]
            )
            # the time is that of the first recorded sample below the limit, after the step
            result = simulate_case(context, cases[excursion["run_id"]])
            below = np.flatnonzero(result.contraction < 3e-3)
            assert excursion["time_s"] == pytest.approx(result.time[below[0]])
            assert excursion["time_s"] > 0.5


def test_every_law_keeps_its_command_finite_and_saturated_under_every_fault(swept):  # noqa: ANN001
    spec, outcome = swept
    assert len(outcome.rows) == spec.run_count
    for row in outcome.rows:
        assert row["status"] not in ("error", "refused"), row["message"]
        assert row["command_finite"] and row["command_within_limit"], row
    for group in outcome.summary["groups"]:
        assert group["commands_finite_and_saturated"]


def test_each_fault_changes_what_it_should(swept):  # noqa: ANN001
    spec, outcome = swept
    by_key = {(r["law"], r["sample"], r["scenario"]): r for r in outcome.rows}
    for law in ("smc", "qsmc"):
        for sample in range(spec.samples):
            nominal = by_key[(law, sample, "nominal")]["rms_error_m"]
            assert by_key[(law, sample, "supply drop")]["rms_error_m"] > nominal
            for scenario in ("position stuck", "glitch and slow valve"):
                assert by_key[(law, sample, scenario)]["rms_error_m"] != nominal, scenario
            noisy = by_key[(law, sample, "noisy pressure")]["rms_error_m"]
            if law == "qsmc":  # model-free: it never reads the pressure, so noise there changes nothing
                assert noisy == nominal
            else:  # SMC's observer does
                assert noisy != nominal
