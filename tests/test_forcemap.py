"""Force maps, the Festo catalog fits (issue 12) and preset inheritance."""

import math
from pathlib import Path

import numpy as np
import pytest

from famsim.catalog import (
    PRESET_MODELS,
    catalog,
    fit_catalog,
    fitting_data,
    held_out_prediction,
    preset_fit,
    pressure_linearity_residuals,
    start_document,
    suspect,
)
from famsim.cli import main
from famsim.config import ConfigError, load_plant, parse_plant
from famsim.data import read_force_map, read_quasi_static, series_labels
from famsim.forcemap import model_curve, model_forces


def test_force_map_is_read_as_series_of_pressures():
    data = catalog("festo-dmsp-20")
    assert data.relative and data.pressure.shape == data.force.shape
    assert len(set(data.series.tolist())) == 7  # one per pressure, 0 to 600 kPa
    assert (data.force < 0).any() and (data.contraction < 0).any()


def test_load_file_branches_stay_within_a_series(tmp_path):
    path = tmp_path / "loads.csv"
    path.write_text(
        "pressure [kPa],contraction [mm],load [N]\n0,0,10\n300,5,10\n600,9,10\n0,0,20\n300,4,20\n"
    )
    test = read_quasi_static(path)
    # without series the drop from 600 to 0 kPa would start a depressurizing branch across the loads
    assert test.pressurizing.tolist() == [True, True, True, True, True]
    assert series_labels(test.load).tolist() == [0, 0, 0, 1, 1]


def test_preset_force_matches_the_catalog_at_rated_pressure():
    plant = load_plant("festo-dmsp-20")
    data = catalog("festo-dmsp-20")
    forces = model_forces(plant, data, plant.geometry.relaxed_length)
    at_rated = (data.pressure == 600e3) & (data.contraction == 0.0)
    assert forces[at_rated][0] == pytest.approx(1515.0, rel=0.03)


SHARED = Path("/work/shared/data/festo")


@pytest.mark.parametrize("muscle", ["festo-dmsp-20", "festo-dmsp-40"])
def test_catalog_fit_with_intervals(muscle):
    # fits the catalog data (the shared development data where present, else the package's copy)
    # on lengths and forces together, without the misread point; every constant gets an interval
    name = {"festo-dmsp-20": "dmsp20_catalog.csv", "festo-dmsp-40": "dmsp40_catalog.csv"}[muscle]
    data = read_force_map(SHARED / name) if (SHARED / name).exists() else catalog(muscle)
    assert np.array_equal(data.force, catalog(muscle).force)  # the package's copy is the shared data
    fit = preset_fit(muscle, fitting_data(muscle, data))
    assert fit.extra["metric"] == "both"
    assert set(fit.estimates) == set(PRESET_MODELS[muscle][2])
    for estimate in fit.estimates.values():
        assert (
            not estimate.at_bound
            and math.isfinite(estimate.low)
            and estimate.low < estimate.value < estimate.high
        )
    # the target: at most 3% of stroke and 3% of max force
    assert fit.accuracy.max_stroke_percent <= 3.0
    assert fit.accuracy.max_force_percent <= 3.0
    assert fit.accuracy.within_target


def test_the_misread_point_is_the_one_off_the_pressure_line():
    # at a held length the catalog's force is linear in the pressure to a few N; the one point left out
    # is the DMSP-20's largest residual by far, and no DMSP-40 point is off by even half as much
    data = catalog("festo-dmsp-20")
    residuals = np.abs(pressure_linearity_residuals(data))
    worst = int(np.nanargmax(residuals))
    assert suspect("festo-dmsp-20", data)[worst] and suspect("festo-dmsp-20", data).sum() == 1
    assert data.pressure[worst] == 200e3 and data.contraction[worst] == pytest.approx(0.12)
    assert residuals[worst] > 1.5 / 100 * np.abs(data.force).max()
    assert residuals[worst] > 10 * np.nanmedian(residuals)
    assert residuals[worst] > 1.5 * np.sort(residuals[np.isfinite(residuals)])[-2]
    forty = catalog("festo-dmsp-40")
    assert np.nanmax(np.abs(pressure_linearity_residuals(forty))) < 1.5 / 100 * np.abs(forty.force).max()
    assert not suspect("festo-dmsp-40", forty).any()


@pytest.mark.parametrize("muscle", ["festo-dmsp-20", "festo-dmsp-40"])
def test_preset_force_falls_with_contraction_at_every_pressure(muscle):
    # one length holds each force on the pressurised curves (the holding length and the equilibrium need
    # it), with C20 of either sign
    plant = load_plant(muscle)
    x = np.linspace(-0.05, 0.25, 301) * plant.geometry.relaxed_length
    for pressure in np.linspace(50e3, 600e3, 12):
        assert np.all(np.diff(model_curve(plant, pressure, x)) < 0.0)
    # unpressurised, the DMSP-40's compressed tube (C20 < 0) turns back past 12% of contraction, as the
    # catalog's own zero-pressure line does (-443 N at 17%, -405 N at 25%): by less than 1% of max force
    unpressurised = model_curve(plant, 0.0, x)
    rising = np.diff(unpressurised) >= 0.0
    assert not rising[x[1:] < 0.1 * plant.geometry.relaxed_length].any()
    assert unpressurised[-1] - unpressurised.min() < 0.01 * np.abs(catalog(muscle).force).max()


def test_the_summary_names_the_worst_point():
    # on the whole catalog (misread point kept), the DMSP-20 preset's worst stroke error is that point
    from famsim.forcemap import force_map_accuracy

    accuracy = force_map_accuracy(load_plant("festo-dmsp-20"), [catalog("festo-dmsp-20")])
    assert accuracy.worst_stroke_point() == "200 kPa at 12.0% of L0"
    assert "worst at 200 kPa at 12.0% of L0" in accuracy.summary()
    assert accuracy.max_stroke_percent > 3.0  # that one point, reported, not hidden


def test_end_region_keys_need_the_end_region_model():
    document = start_document("festo-dmsp-20")
    document["geometry"]["end_deficit"] = 0.3
    with pytest.raises(ConfigError, match="end_deficit"):
        parse_plant(document, "x")
    document["geometry"]["end_model"] = "end-region"
    assert parse_plant(document, "x").ends.deficit == 0.3


def test_stroke_metric_leaves_out_the_flat_unpressurised_curve():
    fit = preset_fit("festo-dmsp-40")
    a = fit.accuracy
    assert np.isnan(a.displacement_errors[~a.pressurised]).all()
    assert math.isfinite(a.max_stroke_percent)
    assert a.series[0].pressure == 0.0 and a.series[0].to_dict()["max_abs_percent_of_stroke"] is None


def test_fitting_lengths_lowers_the_length_error_of_a_force_fit():
    force_fit = fit_catalog("festo-dmsp-40", "none", True, metric="force").accuracy
    both = fit_catalog("festo-dmsp-40", "none", True, metric="both").accuracy
    assert both.max_stroke_percent < force_fit.max_stroke_percent


@pytest.mark.parametrize("muscle", ["festo-dmsp-20", "festo-dmsp-40"])
def test_held_out_curves_are_predicted(muscle):
    # fitted on five pressure curves, the other two (200 and 500 kPa) within the 4% of stroke;
    # also the lowest and highest curves, predicted by extrapolation in pressure
    held = held_out_prediction(muscle)
    assert held["held_out_kpa"] == [200.0, 500.0]
    assert held["held_out_max_percent_of_stroke"] <= 4.0
    extrapolated = held_out_prediction(muscle, (100.0, 600.0))
    assert extrapolated["held_out_max_percent_of_stroke"] <= 4.0


def test_a_parameter_at_its_bound_leaves_the_others_their_intervals():
    fit = fit_catalog("festo-dmsp-20", "none", True)
    bound = [e for e in fit.estimates.values() if e.at_bound]
    assert bound and all(e.value == 0.0 for e in bound)  # written as the bound itself
    assert all(math.isfinite(e.low) for e in fit.estimates.values() if not e.at_bound)


def test_preset_inheritance(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('[preset]\nbase = "festo-dmsp-20"\n[geometry]\nrelaxed_length = "300 mm"\n')
    plant, base = load_plant(path), load_plant("festo-dmsp-20")
    assert plant.geometry.relaxed_length == pytest.approx(0.3)
    assert plant.geometry.relaxed_braid_angle == base.geometry.relaxed_braid_angle
    assert plant.tube == base.tube and plant.ends == base.ends and plant.name == "mine"
    loop = tmp_path / "loop.toml"
    loop.write_text('[preset]\nbase = "loop.toml"\n')
    with pytest.raises(ConfigError, match="itself"):
        load_plant(loop)


def test_mullins_refused_on_a_force_map(tmp_path, capsys):
    data = str(catalog("festo-dmsp-20").source)
    code = main(
        [
            "fit",
            "quasi-static",
            data,
            "--preset",
            "festo-dmsp-20",
            "--mullins",
            "--out",
            str(tmp_path / "x.toml"),
        ]
    )
    assert code == 2 and "loading history" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()


def test_summary_of_an_empty_branch_has_no_nan():
    from famsim.identify import displacement_accuracy

    accuracy = displacement_accuracy(
        np.array([0.001, 0.002]), np.array([0.001, 0.0025]), np.array([True, True]), "quasi-static"
    )
    text = accuracy.summary()
    assert "nan" not in text and "depressurizing max no data" in text


def _own_force_map(tmp_path, plant_name, bias_n=0.0):
    """A force map the preset itself produces, written as a user's CSV, plus ``bias_n`` [N]."""
    plant = load_plant(plant_name)
    pressures = np.repeat([0.0, 300e3, 600e3], 6)
    relative = np.tile(np.linspace(-0.02, 0.15, 6), 3)
    from famsim.data import ForceMapData

    blank = ForceMapData("own", pressures, relative, np.zeros_like(relative), True, series_labels(pressures))
    force = model_forces(plant, blank, plant.geometry.relaxed_length) + bias_n
    path = tmp_path / "own_map.csv"
    from famsim.files import write_csv

    write_csv(
        path,
        {"pressure [kPa]": pressures / 1e3, "relative contraction [1]": relative, "force [N]": force},
    )
    return path, force


def test_compare_on_the_presets_own_force_map_is_exact(tmp_path, capsys):
    path, force = _own_force_map(tmp_path, "festo-dmsp-40")
    code = main(["compare", "--preset", "festo-dmsp-40", str(path), "--out", str(tmp_path / "cmp"), "--json"])
    assert code == 0
    import json

    metrics = json.loads(capsys.readouterr().out)
    overall = metrics["force_map"]
    assert overall["max_abs_percent_of_max_force"] < 1e-9
    # the holding lengths are roots found by bisection to machine precision
    assert overall["max_abs_percent_of_stroke"] < 1e-6
    assert overall["max_force_n"] == pytest.approx(np.abs(force).max())
    names = {Path(p).name for p in metrics["written"]}
    assert {"own_map_comparison.csv", "own_map_model.png", "own_map_error.png", "metrics.json"} <= names


def test_compare_force_error_is_the_bias_over_the_largest_force(tmp_path, capsys):
    bias = 12.5  # [N]
    path, force = _own_force_map(tmp_path, "festo-dmsp-40", bias_n=bias)
    code = main(["compare", "--preset", "festo-dmsp-40", str(path), "--out", str(tmp_path / "cmp")])
    out = capsys.readouterr().out
    assert code == 0 and "force map:" in out
    import json

    metrics = json.loads((tmp_path / "cmp" / "metrics.json").read_text())
    expected = bias / np.abs(force).max() * 100.0  # the model is short by the bias everywhere
    assert metrics["force_map"]["max_abs_percent_of_max_force"] == pytest.approx(expected, rel=1e-9)
    table = np.genfromtxt(tmp_path / "cmp" / "own_map_comparison.csv", delimiter=",", names=True)
    assert np.allclose(table["force_error__of_max_force"], -expected, rtol=1e-9)


def _captured_figure(monkeypatch):
    from famsim import plot

    captured = []
    monkeypatch.setattr(plot, "_save", lambda figure, path: captured.append(figure) or Path(path))
    return plot, captured


def test_force_map_figure_draws_one_curve_per_pressure(tmp_path, monkeypatch):
    plot, captured = _captured_figure(monkeypatch)
    from famsim.forcemap import compare_force_maps

    data = catalog("festo-dmsp-20")
    compare_force_maps(load_plant("festo-dmsp-20"), [data], tmp_path, figures=True)
    model_figure = captured[0]
    lines = model_figure.axes[0].get_lines()
    pressures = sorted(set(data.pressure.tolist()))
    # per pressure a marker series and a model line, plus the zero-force axis line
    assert len(lines) == 2 * len(pressures) + 1
    for line in lines[:-1]:  # no curve spans more than one pressure's range of lengths
        x = np.asarray(line.get_xdata()) / 100.0
        assert x.min() >= data.contraction.min() - 1e-12 and x.max() <= data.contraction.max() + 1e-12
    assert len(model_figure.axes[0].get_legend().get_texts()) == len(pressures)


def test_load_file_figure_has_no_line_from_one_load_to_the_next(monkeypatch):
    plot, captured = _captured_figure(monkeypatch)
    pressure = np.array([0.0, 300e3, 600e3, 300e3, 0.0, 0.0, 300e3, 600e3])
    load = np.array([10.0] * 5 + [20.0] * 3)
    contraction = pressure * 1e-8
    pressurizing = np.array([True, True, True, False, False, True, True, True])
    plot.quasi_static_comparison_figure(
        pressure, contraction, contraction, pressurizing, "t", Path("x.png"), load=load
    )
    lines = captured[0].axes[0].get_lines()
    # load 10 N: both branches; load 20 N: pressurizing only; each a data and a model line
    assert len(lines) == 2 * 3
    sizes = sorted(len(line.get_xdata()) for line in lines)
    assert sizes == [2, 2, 3, 3, 3, 3]  # 10 N up: 3 rows, 10 N down: 2, 20 N up: 3


def test_mullins_refused_when_the_data_never_reloads(tmp_path, capsys):
    plant = load_plant("pam-23mm-full")
    from famsim.data import QuasiStaticData
    from famsim.identify import quasi_static_contractions, reloaded_rows

    up = np.linspace(0.0, plant.fluid.rated_pressure, 10)
    blank = QuasiStaticData("up", up, np.zeros_like(up), np.zeros_like(up), np.ones_like(up, dtype=bool))
    x = quasi_static_contractions(plant, [blank])
    assert reloaded_rows([QuasiStaticData("up", up, x, 0 * up, blank.pressurizing)]) == 0
    # one cycle down again reloads below the maximum on every row but the top
    cycle = np.concatenate([x, x[::-1][1:]])
    down = QuasiStaticData("cycle", np.concatenate([up, up[::-1][1:]]), cycle, 0 * cycle, cycle > -1)
    assert reloaded_rows([down]) == int(np.sum(x[::-1][1:] < x.max() - 1e-3 * x.max()))
    from famsim.files import write_csv

    write_csv(tmp_path / "up.csv", {"pressure [kPa]": up / 1e3, "contraction [mm]": x * 1e3})
    code = main(
        [
            "fit",
            "quasi-static",
            str(tmp_path / "up.csv"),
            "--preset",
            "pam-23mm-full",
            "--mullins",
            "--out",
            str(tmp_path / "x.toml"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "no loading history" in err and err.count("\n") == 1
    assert not (tmp_path / "x.toml").exists()


def test_show_prints_the_end_model(capsys):
    assert main(["show", "festo-dmsp-20"]) == 0
    out = capsys.readouterr().out
    assert "end_model = end-region" in out and "c20 = " in out
    assert main(["show", "pam-23mm-full"]) == 0
    assert "end_model" not in capsys.readouterr().out  # Gaylord's cylinder: nothing to show


def test_the_report_section_renders_the_study_table_and_the_evidence():
    from famsim.reproduce import render_festo

    estimate = {"value": 0.43, "unit": "rad", "interval_95": [0.42, 0.44], "at_bound": False}
    accuracy = {"max_abs_percent_of_max_force": 1.2, "max_abs_percent_of_stroke": 2.4, "within_target": True}
    festo = {
        "study": [
            {
                "muscle": "festo-dmsp-20",
                "end_model": "end-region",
                "tube": "+ Yeoh C20",
                "braid_angle": "fitted",
                "theta0_deg": 24.47,
                "max_percent_of_max_force": 1.15,
                "rms_percent_of_max_force": 0.41,
                "max_percent_of_stroke_pressurised": 2.36,
            }
        ],
        "presets": {
            "festo-dmsp-20": {
                "end_model": "end-region",
                "tube": "Mooney-Rivlin + C3 + Yeoh C20",
                "accuracy": accuracy,
                "accuracy_with_every_catalog_point": dict(accuracy, max_abs_percent_of_stroke=7.6),
                "estimates": {"braid_angle": estimate},
            }
        },
        "misread_points": {
            "festo-dmsp-20": {
                "median_abs_residual_n": 2.3,
                "max_force_n": 2219.0,
                "largest": [
                    {
                        "pressure_kpa": 200.0,
                        "relative_contraction": 0.12,
                        "residual_n": 41.7,
                        "left_out": True,
                    }
                ],
            }
        },
        "held_out": [
            {
                "muscle": "festo-dmsp-20",
                "held_out_kpa": [200.0, 500.0],
                "held_out_max_percent_of_stroke": 1.1,
                "held_out_max_percent_of_max_force": 0.98,
                "held_out_stroke_m": 0.05,
                "held_out_max_force_n": 1963.0,
            }
        ],
    }
    text = "\n".join(render_festo(festo))
    assert "| festo-dmsp-20 | end-region | + Yeoh C20 | fitted | 24.47 | 1.15 | 0.41 | 2.36 |" in text
    assert "200 kPa at 12.0%: +41.7 N (left out)" in text
    assert "theta0 24.637 deg" in text and "(with the misread point: 1.20% and 7.60%)" in text
    assert "held out 200, 500 kPa: max 1.1% of stroke" in text and ": met." in text


def test_a_user_fit_of_a_300_mm_dmsp_20_reaches_the_target(tmp_path, capsys):
    # as a user would: their own length (inheritance), the catalog as their CSV (without the misread
    # point), `fit quasi-static --fit-geometry` from the preset; the curves are relative to L0, so the
    # accuracy is the preset's own
    import json

    from famsim.files import write_csv

    data = fitting_data("festo-dmsp-20")
    write_csv(
        tmp_path / "map.csv",
        {
            "pressure [kPa]": data.pressure / 1e3,
            "relative contraction [1]": data.contraction,
            "force [N]": data.force,
        },
    )
    (tmp_path / "mine.toml").write_text(
        '[preset]\nbase = "festo-dmsp-20"\n[geometry]\nrelaxed_length = "300 mm"\n'
    )
    out = tmp_path / "fitted.toml"
    code = main(
        [
            "fit",
            "quasi-static",
            str(tmp_path / "map.csv"),
            "--preset",
            str(tmp_path / "mine.toml"),
            "--fit-geometry",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary["estimates"]) == {"braid_angle", "c1", "c2", "c3", "c20", "end_deficit", "end_decay"}
    assert summary["accuracy"]["within_target"]
    fitted = load_plant(out)
    assert fitted.geometry.relaxed_length == pytest.approx(0.3) and fitted.ends.deficit > 0.0


def test_a_fit_trial_compiles_to_the_tree_a_whole_compilation_gives():
    from famsim.fields import compile_tree
    from famsim.forcemap import _compiled_beside
    from famsim.identify import with_values

    plant = load_plant("festo-dmsp-20")
    base = plant.compiled()
    for values in (
        {"braid_angle": 0.41, "c1": 1.1e5},
        {"c3": 2.5e5, "end_deficit": 0.4},
        {"relaxed_length": 0.2, "c20": 3.0e4},
        {"contraction_stop": 0.04},  # a top-level value: the whole tree
    ):
        names = [n for n in values if n != "contraction_stop"]
        trial = with_values(plant, {n: values[n] for n in names})
        if "contraction_stop" in values:
            trial = trial.replace(contraction_stop=values["contraction_stop"])
        assert repr(_compiled_beside(trial, plant, base)) == repr(compile_tree(trial))
        assert repr(_compiled_beside(trial, plant, base)) != repr(base)


def _holding_plus_side_first(p, pressure, force, measured, low, high, step, halvings_end=True):
    """The holding contraction as forcemap searched it before it took the residual's side
    first: the ``+step`` side walked first, to its end when its root was on the other side;
    without ``halvings_end``, as it was before its bisection stopped at its fixed point
    (always 60 halvings)."""
    from famsim.quasistatic import static_residual

    start = static_residual(measured, pressure, 1.0, force, p)
    if start == 0.0:
        return measured
    best = math.nan
    for direction in (1.0, -1.0):
        a, fa = measured, start
        while True:
            b = a + direction * step
            if b < low or b > high:
                break
            fb = static_residual(b, pressure, 1.0, force, p)
            if math.isfinite(fb) and math.isfinite(fa) and (fb > 0.0) != (fa > 0.0):
                for _ in range(60):
                    middle = 0.5 * (a + b)
                    fm = static_residual(middle, pressure, 1.0, force, p)
                    ended = middle == a or middle == b
                    if (fm > 0.0) == (fa > 0.0):
                        a, fa = middle, fm
                    else:
                        b = middle
                    if ended and halvings_end:
                        break
                root = 0.5 * (a + b)
                if math.isnan(best) or abs(root - measured) < abs(best - measured):
                    best = root
                break
            a, fa = b, fb
            if not math.isnan(best) and abs(a - measured) >= abs(best - measured):
                break
    return best


def test_the_holding_contraction_is_that_of_sixty_halvings_to_the_bit():
    from famsim.forcemap import _holding_all, pressurised_points

    plant = load_plant("festo-dmsp-20")
    data = catalog("festo-dmsp-20")
    keep = pressurised_points(data)
    length = plant.geometry.relaxed_length
    pressures, forces = data.pressure[keep], data.force[keep] * 1.03  # off the model's own curve
    measured = data.contraction_at(length)[keep]
    low = -(plant.geometry.braid_length - length) * (1.0 - 1e-6)
    high = plant.geometry.contraction_limit * (1.0 - 1e-6)
    p = plant.compiled()
    fast = _holding_all(p, pressures, forces, measured, low, high, 2e-3 * length)
    slow = [
        _holding_plus_side_first(p, *args, low, high, 2e-3 * length, halvings_end=False)
        for args in zip(pressures, forces, measured)
    ]
    assert np.isfinite(fast).sum() > 10
    assert np.asarray(slow).tobytes() == fast.tobytes()


@pytest.mark.parametrize("scale", [1.03, 0.97, 1.0])
def test_the_holding_search_from_the_residuals_side_finds_the_plus_side_first_root_to_the_bit(scale):
    from famsim.forcemap import _holding_all, pressurised_points
    from famsim.quasistatic import static_residual

    plant = load_plant("festo-dmsp-20")
    data = catalog("festo-dmsp-20")
    keep = pressurised_points(data)
    length = plant.geometry.relaxed_length
    measured = data.contraction_at(length)[keep]
    # forces off the model's curve either way (roots on both sides of the measured length),
    # and a few it holds nowhere (NaN)
    pressures = data.pressure[keep]
    forces = data.force[keep] * scale
    forces[:3] = np.nan
    low = -(plant.geometry.braid_length - length) * (1.0 - 1e-6)
    high = plant.geometry.contraction_limit * (1.0 - 1e-6)
    p = plant.compiled()
    sides = np.array([static_residual(x, P, 1.0, F, p) > 0.0 for P, F, x in zip(pressures, forces, measured)])
    assert sides.any() and not sides.all()  # both sides searched first somewhere
    fast = _holding_all(p, pressures, forces, measured, low, high, 2e-3 * length)
    reference = [
        _holding_plus_side_first(p, *args, low, high, 2e-3 * length)
        for args in zip(pressures, forces, measured)
    ]
    assert np.isnan(fast[:3]).all() and np.isfinite(fast).sum() > 10
    assert np.asarray(reference).tobytes() == fast.tobytes()


def test_a_fits_remembered_trial_sections_compile_to_what_the_whole_trial_gives():
    from famsim.forcemap import _compiled_beside, _TrialMirrors
    from famsim.identify import _channels_vector

    plant = load_plant("festo-dmsp-20")
    base = plant.compiled()
    names = ("braid_angle", "c1", "c2", "c3", "c20", "end_deficit", "end_decay", "relaxed_length")
    trials = _TrialMirrors.for_plant(plant, names)
    vector = _channels_vector(plant, list(names))
    start = np.array([0.42, 1.1e5, 2e4, 0.6, -3e3, 0.4, 0.03, 0.3])
    points = [start] + [
        start * np.where(np.arange(len(names)) == i, 1.0 + 1e-7, 1.0) for i in range(len(names))
    ]
    for values in points + points[::-1]:  # the second pass from the memory
        geometry, mirror = trials(values)
        trial = vector(values)
        assert geometry == trial.geometry
        assert repr(mirror) == repr(_compiled_beside(trial, plant, base)) == repr(trial.compiled())
    assert sum(len(kept) for kept in trials.kept.values()) < 2 * len(points)  # sections were reused
    assert _TrialMirrors.for_plant(plant, ("c1", "dead_volume")) is None  # a top-level value: whole trials
    assert _TrialMirrors.for_plant(plant, ("braid_angle", "relaxed_diameter")) is None


def test_a_force_map_fit_gives_the_same_bits_without_its_memories_and_compiled_entries(monkeypatch):
    import famsim.forcemap as forcemap

    plant = load_plant("festo-dmsp-40")
    data = fitting_data("festo-dmsp-40")
    data = data.select(np.isin(data.pressure, [0.0, 3e5, 6e5]))
    names = ("braid_angle", "c1")

    def fit():
        result = forcemap.fit_force_map(plant, [data], names, metric="both")
        return result.to_dict(), result.accuracy.displacement_errors.tobytes()

    remembered = fit()
    monkeypatch.setattr(forcemap._TrialMirrors, "for_plant", classmethod(lambda cls, plant, names: None))
    monkeypatch.setattr(forcemap, "RECENT_ANSWERS", 0)
    monkeypatch.setattr(forcemap, "_CompiledEntry", lambda function: function)
    assert fit() == remembered


def test_a_catalog_fit_is_made_once_and_each_preset_fit_is_the_studys():
    from famsim.catalog import _FITS, _parameters

    for end_model, second_order, names in PRESET_MODELS.values():
        # the study's fitted-angle fit of the preset's model is the preset's own fit
        assert _parameters(end_model, True, second_order) == names
    _FITS.clear()
    data = fitting_data("festo-dmsp-40")
    first = fit_catalog("festo-dmsp-40", "none", False, data)
    assert fit_catalog("festo-dmsp-40", "none", False, data) is first
    other = data.select(data.pressure > 0.0)
    assert fit_catalog("festo-dmsp-40", "none", False, other) is not first  # other data, another fit
    assert len(_FITS) == 2


def test_a_fits_plain_sections_are_put_in_their_base_mirror_and_the_others_built():
    """The tube and the end model check and derive nothing: a trial's mirror of them is the
    base mirror with the fitted floats put in (the test above compares it with a whole
    compilation); a section that derives compiled values (the valve's gain, the load's
    weight) or a value that is not a plain float is built and compiled as before."""
    from famsim.forcemap import _plain_section, _TrialMirrors

    plant = load_plant("festo-dmsp-20")
    trials = _TrialMirrors.for_plant(plant, ("braid_angle", "c1", "c3", "end_deficit"))
    assert trials.plain == {"tube": True, "ends": True}
    assert _plain_section(plant, "valve", ["max_area"]) is False  # COMPILED_DERIVED
    assert _plain_section(plant, "load", ["moving_mass"]) is False  # a __post_init__
    assert _plain_section(plant, "ends", ["model"]) is False  # a choice, not a float
    assert _plain_section(plant, "tube", ["no_such_field"]) is False
