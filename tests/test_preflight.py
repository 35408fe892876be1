"""Checks before any run: each bad trajectory, stand or integrator step refused (exit 2) or
warned about, from arithmetic alone (no run started, nothing large allocated)."""

from __future__ import annotations

import copy
import tomllib
import tracemalloc
from pathlib import Path

import pytest

from famsim.cli import main
from famsim.config import ConfigError, load_plant
from famsim.experiments.spec import parse_experiment
from famsim.preflight import (
    BYTES_PER_SAMPLE,
    MEMORY_SHARE,
    PreflightError,
    check_frequency,
    check_run_size,
    flow_demand,
    holdable_stroke,
)
from famsim.trajectory import sine

SMALL = Path(__file__).parent / "experiments" / "small.toml"
BASE = tomllib.loads(SMALL.read_text())


def _document(trajectory: dict | None = None, **stand: str) -> dict:
    document = copy.deepcopy(BASE)
    if trajectory is not None:
        document["trajectories"][0] = {"name": "move", **trajectory}
    document["stand"].update(stand)
    return document


def _write(tmp_path: Path, document: dict) -> Path:
    """The small file with its first trajectory's duration changed, as text."""
    text = SMALL.read_text().replace(
        'transition_time = "2 s"\ncycles = 1', 'transition_time = "2 s"\ncycles = 200000'
    )
    assert text != SMALL.read_text()
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


def _refused(document: dict, match: str) -> None:
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=match):
            parse_experiment(document, "bad.toml")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 50e6  # refused from the arithmetic, not after building gigabytes


SINE = {"kind": "sine", "offset": "11.8 mm", "amplitude": "3 mm", "frequency": "0.5 Hz", "duration": "8 s"}


def test_a_ten_day_run_is_refused_for_its_memory():
    _refused(
        _document({**SINE, "duration": "10 days"}), r"keeps 8\.64e\+08 samples.*more than 25% of this machine"
    )


def test_two_hundred_thousand_cycles_are_refused_before_the_wave_is_built():
    wave = {
        "kind": "square-like",
        "offset": "11.8 mm",
        "amplitude": "3 mm",
        "transition_time": "2 s",
        "cycles": 200000,
    }
    _refused(_document(wave), r"trajectories\[0\]` \(move\).*samples.*shorten it")


def test_a_nanosecond_integrator_step_is_refused_for_its_time():
    _refused(
        _document(None, integrator_step="1 ns"), r"integrator steps of 1e-09 s.*raise the integrator step"
    )


def test_a_sine_beyond_the_stroke_is_refused_with_the_stroke_it_can_hold():
    document = _document({**SINE, "offset": "30 mm", "amplitude": "10 mm"})  # 20 to 40 mm on a 34 mm PAM
    _refused(
        document,
        r"reaches 40 mm, beyond the 3\d(\.\d+)? mm the stand can hold.*keep offset \+ amplitude below",
    )


def test_a_ham_sine_from_20_to_40_mm_is_refused_on_its_32_mm_stroke():
    document = _document({**SINE, "offset": "30 mm", "amplitude": "10 mm"}, plant="ham-a12-full")
    _refused(document, r"beyond the 32\.3 mm")


def test_a_sine_at_the_nyquist_frequency_is_refused():
    _refused(
        _document({**SINE, "frequency": "500 Hz", "amplitude": "0.1 mm"}),
        r"500 Hz, at or above the controller's "
        r"Nyquist frequency 500 Hz",
    )


def test_a_transition_too_short_for_the_controller_is_refused():
    wave = {
        "kind": "square-like",
        "offset": "11.8 mm",
        "amplitude": "0.1 mm",
        "transition_time": "2 ms",
        "cycles": 1,
    }
    _refused(_document(wave), r"content up to 1000 Hz")


def test_content_above_the_valve_bandwidth_is_warned_about():
    assert check_frequency(sine(0.01, 1e-4, 150.0, 1.0), 1e-3, 100.0, "here") == [
        "here: the reference carries content up to 150 Hz, above the valve's 100 Hz bandwidth: the valve cannot "
        "follow it; slow the reference"
    ]
    assert check_frequency(sine(0.01, 1e-4, 50.0, 1.0), 1e-3, 100.0, "here") == []


def test_more_flow_than_the_valve_supplies_is_warned_about_and_demands_saturation():
    plant = load_plant("pam-23mm-full")
    shares = [
        flow_demand(plant, sine(15.88e-3, 12.7e-3, frequency, 8.0))[0] for frequency in (0.25, 0.5, 1.0)
    ]
    assert shares[0] < shares[1] < 1.0 < shares[2]  # the need grows with the speed; 1 Hz is beyond the valve
    document = _document(
        {**SINE, "offset": "15.88 mm", "amplitude": "12.7 mm", "frequency": "1 Hz"}, plant="pam-23mm-full"
    )
    spec = parse_experiment(document, "fast.toml")
    assert spec.trajectory("move").demands_saturation
    assert any("times the flow the valve supplies" in w for w in spec.warnings)
    assert not parse_experiment(_document(), "ok.toml").trajectory("move").demands_saturation


def test_the_holdable_stroke_is_the_free_stroke_of_an_unloaded_pam():
    from famsim.quasistatic import max_stroke

    plant = load_plant("pam-23mm-full")
    assert holdable_stroke(plant) == pytest.approx(max_stroke(plant, plant.fluid.supply_pressure), abs=2e-6)


def test_run_size_arithmetic():
    memory = 8 * 2**30
    share = MEMORY_SHARE * memory / BYTES_PER_SAMPLE  # samples that fit
    assert check_run_size(0.999 * share * 1e-3, 1e-3, 1e-3, stages=1, memory=memory) == []
    with pytest.raises(PreflightError, match="more than 25% of this machine's 8.59 GB"):
        check_run_size(1.001 * share * 1e-3, 1e-3, 1e-3, stages=1, memory=memory)
    slow = check_run_size(1000.0, 1e-3, 1e-5, where="here", memory=memory)  # 1e8 steps, 60 s
    assert len(slow) == 1 and slow[0].startswith("here: 1 run(s) of 1e+08 integrator steps each")
    with pytest.raises(PreflightError, match="positive"):
        check_run_size(-1.0, 1e-3, 1e-4)


@pytest.mark.parametrize(
    "options, message",
    [
        (["--duration", "10 days"], "--duration/--step: .*samples.*shorten it"),
        (["--step", "1 ns"], "--duration/--step: 1e\\+10 integrator steps.*raise the integrator step"),
    ],
)
def test_validate_refuses_runs_too_large_with_exit_2(tmp_path, capsys, options, message):
    assert main(["validate", "pam-23mm-linear", "--out", str(tmp_path / "v"), *options]) == 2
    assert pytest.importorskip("re").search(message, capsys.readouterr().err)
    assert not (tmp_path / "v").exists()


def test_run_refuses_a_bad_trajectory_with_exit_2_and_prints_warnings(tmp_path, capsys):
    bad = _write(tmp_path, {})
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert "famsim: error:" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_flow_demand_finds_each_rest_once_and_the_same_as_point_by_point(monkeypatch):  # noqa: ANN001
    """A reference that holds (a step: flat before and after) repeats positions; the flow
    demand finds the rest pressure of each distinct position once, and its answer is the one
    found by solving every point (the rests of the same position are the same, bit for bit)."""
    import math

    import numpy as np

    import famsim.closed_loop as closed_loop
    from famsim.trajectory import step

    plant = load_plant("pam-23mm-full")
    reference = step(4e-3, 14e-3, 2.0, 6.0)  # 4 mm to 14 mm at 2 s, 6 s long
    solved = []
    original = closed_loop.resting_state

    def counted(params, contraction):  # noqa: ANN001, ANN202
        solved.append(contraction)
        return original(params, contraction)

    monkeypatch.setattr(closed_loop, "resting_state", counted)
    share, when = flow_demand(plant, reference)
    positions = reference.evaluate(np.linspace(0.0, reference.duration, 200)).position
    assert sorted(solved) == sorted(set(positions.tolist()))  # each distinct position once
    assert len(solved) < len(positions)  # and the holds' repeats not again
    monkeypatch.setattr(closed_loop, "resting_state", original)
    # point by point, as before the memory: every point's rest solved
    vector = plant.compiled()
    pressures = np.array([original(vector, float(x))[2] for x in positions])
    rebuilt = _share_from(plant, reference, pressures)
    assert (share, when) == rebuilt
    assert math.isfinite(share)


def _share_from(plant, reference, pressure):  # noqa: ANN001, ANN202
    """:func:`flow_demand`'s peak from given rest pressures (its loop, written out)."""
    import math

    import numpy as np

    from famsim.plant import derivatives
    from famsim.preflight import LOW_PRESSURE_SHARE

    time = np.linspace(0.0, reference.duration, 200)
    ref = reference.evaluate(time)
    needed = np.gradient(pressure, time)
    limit, low = plant.valve.max_command, LOW_PRESSURE_SHARE * plant.fluid.supply_pressure
    peak, at = 0.0, 0.0
    for k in range(200):
        if (ref.velocity[k] == 0.0 and needed[k] == 0.0) or (needed[k] < 0.0 and pressure[k] < low):
            continue
        command = limit if needed[k] > 0.0 else -limit
        given = derivatives(
            float(time[k]),
            float(ref.position[k]),
            float(ref.velocity[k]),
            float(pressure[k]),
            command,
            plant.compiled(),
        )[2]
        share = (
            (math.inf if needed[k] != 0.0 else 0.0)
            if given == 0.0 or (given > 0.0) != (needed[k] > 0.0)
            else needed[k] / given
        )
        if share > peak:
            peak, at = share, float(time[k])
    return peak, at
