"""Measured force maps (issue 12's last must-show): a test machine's record of a muscle cycled in
and out at held pressures, read as series by set value, reduced to the mid-line of its branches,
fitted as a user would (``famsim fit quasi-static``, ``famsim compare``).

The record fitted here is SYNTHETIC (tests/data/README.md): ``tools/make_measured_force_map.py``
from the festo-dmsp-20 preset at 300 mm, with a Maxwell-slip hysteresis band, Mullins softening on
the first cycle, pressure ripple and drift, and noise; its truth is beside it."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from famsim.cli import main
from famsim.config import load_plant
from famsim.data import ForceMapData, held_series, read_force_map
from famsim.files import write_csv
from famsim.forcemap import force_map_accuracy, mid_line

DATA = Path(__file__).resolve().parent / "data"
RECORD = DATA / "synthetic_dmsp20_300mm.csv"
TRUTH = json.loads((DATA / "synthetic_dmsp20_300mm.truth.json").read_text())
MINE = '[preset]\nbase = "festo-dmsp-20"\n[geometry]\nrelaxed_length = "300 mm"\ncontraction_stop = "75 mm"\n'


def _truth_mid_line() -> ForceMapData:
    """The truth's mid-line (the friction-free preset at 300 mm) on its grid, one series a set value."""
    grid = np.array(TRUTH["relative_contraction_grid"])
    pressures, forces, series = [], [], []
    for index, kpa in enumerate(TRUTH["set_pressures_kpa"]):
        pressures.append(np.full(grid.shape, kpa * 1e3))
        forces.append(np.array(TRUTH["mid_line_force_n"][f"{kpa:g}"]))
        series.append(np.full(grid.shape, index))
    return ForceMapData(
        "truth", np.concatenate(pressures), np.tile(grid, len(pressures)), np.concatenate(forces), True,
        np.concatenate(series),
    )  # fmt: skip


def test_the_record_is_read_as_six_held_pressures_with_ripple():
    raw = read_force_map(RECORD)
    assert raw.absolute_length and raw.time is not None
    # 1 to 6 bar, ripple and drift within each; the ramps between them (at a held length) apart
    spans = {label: np.ptp(raw.contraction[raw.series == label]) for label in set(raw.series.tolist())}
    curves = sorted(label for label, span in spans.items() if span > 0.05)
    assert len(curves) == 6 and all(spans[label] < 1e-3 for label in spans if label not in curves)
    for label, kpa in zip(curves, TRUTH["set_pressures_kpa"]):
        p = raw.pressure[raw.series == label]
        assert abs(np.median(p) - kpa * 1e3) < 5e3 and np.ptp(p) > 5e3  # it does ripple
    reduced = mid_line(raw)
    assert len(set(reduced.series.tolist())) == 6 and "11 transitions" in reduced.note
    # the exact repeats of a datasheet are the special case: one series per pressure
    assert held_series(np.array([0.0, 0.0, 1e5, 1e5, 2e5])).tolist() == [0, 0, 1, 1, 2]
    assert held_series(np.array([1e5, 1.15e5, 0.9e5, 1.25e5, 3e5])).tolist() == [0, 0, 0, 1, 2]


def test_a_user_fit_of_the_measured_record_reaches_the_target_against_the_truth(tmp_path, capsys):
    (tmp_path / "mine.toml").write_text(MINE)
    out = tmp_path / "fitted.toml"
    code = main(
        ["fit", "quasi-static", str(RECORD), "--preset", str(tmp_path / "mine.toml"), "--fit-geometry"]
        + ["--out", str(out), "--json"]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert "first cycle of 6 series (Mullins" in summary["reading"][0]
    fitted = load_plant(out)
    # against the synthetic truth's mid-line over its whole range (-3% to 20% of L0)
    accuracy = force_map_accuracy(fitted, [_truth_mid_line()])
    assert accuracy.max_stroke_percent <= 3.0 and accuracy.max_force_percent <= 3.0
    # every fitted constant with an interval, and the interval holds the truth (the preset's own value)
    truth = load_plant("festo-dmsp-20")
    values = {
        "braid_angle": truth.geometry.relaxed_braid_angle,
        "c1": truth.tube.c1,
        "c2": truth.tube.c2,
        "c3": truth.tube.c3,
        "c20": truth.tube.c20,
        "end_deficit": truth.ends.deficit,
        "end_decay": truth.ends.decay,
    }
    assert set(summary["estimates"]) == set(values)
    for name, value in values.items():
        estimate = summary["estimates"][name]
        low, high = estimate["interval_95"]
        assert not estimate["at_bound"] and low < value < high, name
    # the band the model leaves: the synthetic half-band at 6 bar (8 N + 0.07 N/kPa)
    band = summary["accuracy"]["max_hysteresis_half_band_n"]
    assert band == pytest.approx(TRUTH["half_band_n"]["600"], rel=0.1)


def test_a_relaxed_length_3_mm_off_is_fitted_back_from_a_record_of_lengths(tmp_path, capsys):
    # 3 mm (1%) off L0 the fit misses by 7% of max force; with relaxed_length fitted, it finds 300 mm
    (tmp_path / "off.toml").write_text(MINE.replace("300 mm", "297 mm"))
    names = "braid_angle,relaxed_length,c1,c2,c3,c20,end_deficit,end_decay"
    out = tmp_path / "fitted.toml"
    code = main(
        ["fit", "quasi-static", str(RECORD), "--preset", str(tmp_path / "off.toml"), "--parameters", names]
        + ["--out", str(out), "--json"]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["estimates"]["relaxed_length"]["value"] == pytest.approx(0.300, abs=1e-4)
    fitted = load_plant(out)
    assert fitted.geometry.relaxed_length == pytest.approx(0.300, abs=1e-4)
    accuracy = force_map_accuracy(fitted, [_truth_mid_line()])
    assert accuracy.max_stroke_percent <= 3.0 and accuracy.max_force_percent <= 3.0
    # on contractions the file's zero is L0 itself: refused, in one line
    from famsim.catalog import catalog

    _fails_in_one_line(
        capsys,
        ["fit", "quasi-static", catalog("festo-dmsp-20").source, "--preset", "festo-dmsp-20"]
        + ["--parameters", "relaxed_length,c1", "--out", str(tmp_path / "y.toml")],
        "relaxed_length is fitted on force maps of lengths only",
    )


def test_compare_reports_the_mid_line_and_the_band(tmp_path, capsys):
    (tmp_path / "mine.toml").write_text(MINE)
    code = main(
        ["compare", "--preset", str(tmp_path / "mine.toml"), str(RECORD), "--out", str(tmp_path / "c")]
    )
    out = capsys.readouterr().out
    assert code == 0 and "hysteresis half-band up to" in out and "reading" in out
    table = np.genfromtxt(tmp_path / "c" / "synthetic_dmsp20_300mm_comparison.csv", delimiter=",", names=True)
    assert np.all(table["hysteresis_halfband_N"] > 0.0)
    # the preset is the truth: its error on the record's mid-line is the noise's, far inside 3%
    metrics = json.loads((tmp_path / "c" / "metrics.json").read_text())["force_map"]
    assert metrics["max_abs_percent_of_max_force"] < 1.0


def _record(
    tmp_path, cycles=3, band=20.0, first_extra=30.0, reverse_one=True, name="rec.csv", approach=False
):
    """A record of a made-up linear muscle: F = 100 N + 2 N/kPa P - 4 N/mm x, with a Coulomb band
    (+band lengthening, -band shortening) and ``first_extra`` [N] more on the first cycle."""
    x_pass = np.linspace(-5.0, 50.0, 56)  # [mm]
    rows = {"time [s]": [], "pressure [kPa]": [], "contraction [mm]": [], "force [N]": []}
    clock = 0.0
    for kpa in (100.0, 300.0):
        passes = 2 * cycles if (reverse_one or kpa != 300.0) else 1
        x = np.concatenate([x_pass if k % 2 == 0 else x_pass[::-1] for k in range(passes)])
        shortening = np.concatenate([np.full(x_pass.shape, k % 2 == 0) for k in range(passes)])
        if approach:  # from L0 out to the cycle's start, 5 of the 55 mm: not a branch
            x = np.concatenate([np.linspace(0.0, -4.5, 10), x])
            shortening = np.concatenate([np.zeros(10, dtype=bool), shortening])
        p = kpa + 3.0 * np.sin(np.arange(x.shape[0]))
        force = 100.0 + 2.0 * p - 4.0 * x + np.where(shortening, -band, band)
        force[(10 if approach else 0) : 2 * x_pass.shape[0] + (10 if approach else 0)] += first_extra
        rows["time [s]"].append(clock + np.arange(x.shape[0]))
        rows["pressure [kPa]"].append(p)
        rows["contraction [mm]"].append(x)
        rows["force [N]"].append(force)
        clock += x.shape[0] + 10
    path = tmp_path / name
    write_csv(path, {k: np.concatenate(v) for k, v in rows.items()})
    return path


def test_the_mid_line_of_a_coulomb_band_is_the_muscle_and_the_band_its_half_width(tmp_path):
    data = mid_line(read_force_map(_record(tmp_path)))
    assert "first cycle of 2 series" in data.note
    # the plane through each bin is exact for a linear muscle; at the ends the arriving branch plus the band
    expected = 100.0 + 2.0 * data.pressure / 1e3 - 4.0 * data.contraction * 1e3
    assert np.allclose(data.force, expected, atol=1e-6)
    assert np.allclose(data.band, 20.0, atol=1e-6)
    assert len(set(data.series.tolist())) == 2
    # with one cycle, the first is all there is and is kept (its extra 30 N is in the mid-line)
    once = mid_line(read_force_map(_record(tmp_path, cycles=1, name="once.csv")))
    assert "no cycle" in once.note
    assert np.allclose(once.force - (100.0 + 2.0 * once.pressure / 1e3 - 4.0 * once.contraction * 1e3), 30.0)


def test_an_approach_to_the_cycle_is_left_out(tmp_path):
    data = mid_line(read_force_map(_record(tmp_path, approach=True, first_extra=500.0)))
    assert "2 approach passes" in data.note and "first cycle of 2 series" in data.note
    # the first cycle after the approach is the one left out: its extra 500 N is nowhere
    assert np.allclose(
        data.force, 100.0 + 2.0 * data.pressure / 1e3 - 4.0 * data.contraction * 1e3, atol=1e-6
    )


def test_a_datasheet_curve_is_not_reduced():
    from famsim.catalog import catalog

    data = catalog("festo-dmsp-20")
    assert mid_line(data) is data


def _fails_in_one_line(capsys, args, *needles):
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


def test_refusals_name_the_column_and_the_fix(tmp_path, capsys):
    out = str(tmp_path / "x.toml")
    # a record of lengths read with the catalog preset's 200 mm: the relaxed length is named
    _fails_in_one_line(
        capsys,
        ["fit", "quasi-static", str(RECORD), "--preset", "festo-dmsp-20", "--fit-geometry", "--out", out],
        "lengths",
        "relaxed_length",
        "base =",
    )
    # one series moving one way only: no mid-line
    one_way = _record(tmp_path, reverse_one=False, name="one_way.csv")
    _fails_in_one_line(
        capsys,
        ["fit", "quasi-static", str(one_way), "--preset", "festo-dmsp-20", "--out", out],
        "the series at 30",
        "one way only",
    )
    # a time column in a load-at-equilibrium file (no force column)
    (tmp_path / "t.csv").write_text("time [s],pressure [kPa],contraction [mm]\n0,0,0\n1,100,3\n")
    _fails_in_one_line(
        capsys,
        ["fit", "quasi-static", str(tmp_path / "t.csv"), "--preset", "pam-23mm-full", "--out", out],
        "'time [s]'",
        "unless it is a force map",
    )
    # two length columns
    (tmp_path / "two.csv").write_text("pressure [bar],length [mm],contraction [mm],force [N]\n1,300,0,10\n")
    _fails_in_one_line(
        capsys,
        ["compare", "--preset", "festo-dmsp-20", str(tmp_path / "two.csv"), "--out", str(tmp_path / "c")],
        "keep one",
    )
    # a test machine's name for the length: the hint says which of famsim's two it is
    (tmp_path / "pos.csv").write_text("time [s],pressure [bar],position [mm],force [N]\n0,1,300,10\n")
    _fails_in_one_line(
        capsys,
        ["compare", "--preset", "festo-dmsp-20", str(tmp_path / "pos.csv"), "--out", str(tmp_path / "c")],
        "'position [mm]'",
        "'length [mm]'",
        "'contraction [mm]'",
    )
    assert not Path(out).exists()


def test_a_dynamic_run_with_a_load_cell_is_still_a_dynamic_run(tmp_path):
    from famsim.data import DataKind, detect_kind, is_force_map

    path = tmp_path / "run.csv"
    path.write_text(
        "time [s],command [V],pressure [kPa],contraction [mm],force [N]\n0,1,0,0,0\n0.1,1,10,1,5\n"
    )
    assert detect_kind(path) == DataKind.DYNAMIC and not is_force_map(path)
    assert detect_kind(RECORD) == DataKind.QUASI_STATIC and is_force_map(RECORD)


def test_the_fixture_is_what_the_tool_writes():
    # the synthetic record is reproducible from its tool (a fixed seed); nothing in it is measured
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "make_measured_force_map",
        Path(__file__).resolve().parents[1] / "tools" / "make_measured_force_map.py",
    )
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    columns, truth = tool.synthesize(rate_hz=2.0)
    raw = read_force_map(RECORD)
    assert raw.force.shape[0] == columns["force [N]"].shape[0]
    assert np.allclose(raw.force, columns["force [N]"], atol=0.006)
    assert math.isclose(truth["half_band_n"]["600"], TRUTH["half_band_n"]["600"])
