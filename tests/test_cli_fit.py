"""``famsim fit quasi-static | dynamic | c3`` and ``famsim compare``, end to end, and their bad input.

Contract: a fit writes a preset that ``famsim show`` and ``famsim validate`` accept and,
with ``--json``, prints one JSON object with the fitted values in SI, their 95% intervals
and the seed's accuracy; bad input exits with status 2, one line, nothing written.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from famsim.config import load_plant
from famsim.files import write_csv
from famsim.quasistatic import free_contraction_curve
from famsim.rigs import slider
from famsim.simulate import simulate_open_loop
from famsim.validation import square_wave
from test_cli import assert_bad_input, famsim_subprocess, run

TRUTH = "pam-23mm-full"


@pytest.fixture(scope="module")
def measured(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A quasi-static file (kPa, mm) and a 1 s dynamic file of the truth, with noise, and a
    starting preset that is off the truth."""
    folder = tmp_path_factory.mktemp("measured")
    truth = load_plant(TRUTH)
    rng = np.random.default_rng(7)
    curve = free_contraction_curve(truth.compiled(), truth.fluid.rated_pressure, 25)
    write_csv(
        folder / "free.csv",
        {
            "pressure [kPa]": curve.pressure / 1e3,
            "contraction [mm]": curve.contraction * 1e3 + rng.normal(0, 0.05, curve.contraction.size),
        },
    )
    command = square_wave(2.0, 10.0, 1.0, 1e-3)
    response = simulate_open_loop(
        truth.compiled(), slider.initial_state(), command, 1e-3, 1e-4, record_period=1e-3
    )
    n = command.size
    write_csv(
        folder / "square.csv",
        {
            "time [s]": response.time[:n],
            "command [V]": command,
            "pressure [kPa]": response.pressure[:n] / 1e3 + rng.normal(0, 1.0, n),
            "contraction [mm]": response.contraction[:n] * 1e3 + rng.normal(0, 0.05, n),
        },
    )
    preset = (Path(__file__).parents[1] / "src" / "famsim" / "presets" / f"{TRUTH}.toml").read_text(
        encoding="utf-8"
    )
    start = (
        preset.replace('c1 = "0.25 MPa"', 'c1 = "0.18 MPa"')
        .replace("c3 = 3.94862", "c3 = 3.2")
        .replace('damping = "30 N*s/m"', 'damping = "60 N*s/m"')
        .replace('dead_volume = "10 cm^3"', 'dead_volume = "7 cm^3"')
    )
    assert start != preset
    (folder / "start.toml").write_text(start, encoding="utf-8")
    return {
        "folder": folder,
        "free": folder / "free.csv",
        "square": folder / "square.csv",
        "start": folder / "start.toml",
    }


def test_fit_quasi_static_then_dynamic_writes_presets_that_show_and_validate_accept(
    capsys: pytest.CaptureFixture[str],
    measured: dict[str, Path],
) -> None:
    truth = load_plant(TRUTH)
    first = measured["folder"] / "fit1.toml"
    code, out, err = run(
        capsys,
        "fit",
        "quasi-static",
        str(measured["free"]),
        "--preset",
        str(measured["start"]),
        "--out",
        str(first),
        "--json",
    )
    assert code == 0, err
    summary = json.loads(out)
    # plumbing from file to fit: within 4 standard errors (the 95% intervals' coverage is
    # measured over many noise draws in test_identify)
    for name, truth_value in (("c1", truth.tube.c1), ("c2", truth.tube.c2), ("c3", truth.tube.c3)):
        estimate = summary["estimates"][name]
        low, high = estimate["interval_95"]
        assert low < estimate["value"] < high
        assert abs(estimate["value"] - truth_value) <= 4 * estimate["standard_error"], (name, estimate)
    assert summary["accuracy"]["within_seed_accuracy"] is True
    # 25 rising points, and the top repeated (a repeated pressure stays on its branch)
    assert summary["accuracy"]["pressurizing"]["points"] == 26
    code, out, err = run(capsys, "show", str(first), "--json")
    assert code == 0, err
    assert json.loads(out)["tube"]["c3"] == pytest.approx(summary["estimates"]["c3"]["value"], rel=1e-6)

    second = measured["folder"] / "fit2.toml"
    code, out, err = run(
        capsys,
        "fit",
        "dynamic",
        str(measured["square"]),
        "--preset",
        str(first),
        "--out",
        str(second),
        "--json",
    )
    assert code == 0, err
    dynamic = json.loads(out)
    assert set(dynamic["estimates"]) == {
        "damping",
        "coefficient",
        "max_area",
        "dead_volume",
        "initial_pressure_0",
    }
    from famsim.identify import current_value

    for name in ("damping", "coefficient", "max_area", "dead_volume"):
        estimate = dynamic["estimates"][name]
        assert abs(estimate["value"] - current_value(truth, name)) <= 4 * estimate["standard_error"], (
            name,
            estimate,
        )
    assert dynamic["accuracy"]["kind"] == "dynamic" and dynamic["accuracy"]["within_seed_accuracy"]
    code, out, err = run(
        capsys,
        "validate",
        str(second),
        "--out",
        str(measured["folder"] / "val"),
        "--duration",
        "1 s",
        "--no-figures",
    )
    assert code == 0, err


def test_compare_writes_figures_and_metrics_and_flags_a_wrong_preset(
    capsys: pytest.CaptureFixture[str],
    measured: dict[str, Path],
) -> None:
    out_dir = measured["folder"] / "compare"
    code, out, err = run(
        capsys,
        "compare",
        str(measured["free"]),
        str(measured["square"]),
        "--preset",
        TRUTH,
        "--out",
        str(out_dir),
    )
    assert code == 0, err
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert metrics["quasi_static"]["within_seed_accuracy"] and metrics["dynamic"]["within_seed_accuracy"]
    for name in (
        "free_model.png",
        "free_error.png",
        "square_model.png",
        "square_error.png",
        "free_comparison.csv",
        "square_comparison.csv",
    ):
        assert (out_dir / name).stat().st_size > 0, name
    # a deliberately wrong model: the linear-spring variant on the rubber tube's data
    code, out, err = run(
        capsys,
        "compare",
        str(measured["free"]),
        "--preset",
        "pam-23mm-linear",
        "--out",
        str(measured["folder"] / "wrong"),
        "--json",
        "--no-figures",
    )
    assert code == 0, err
    assert json.loads(out)["quasi_static"]["within_seed_accuracy"] is False


def test_fit_c3_regresses_and_predicts(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    presets = ["ham-a12-full", "ham-a15-full", "pam-23mm-full", "pam-39mm-full"]
    code, out, err = run(
        capsys,
        "fit",
        "c3",
        *presets,
        "--out",
        str(tmp_path),
        "--predict",
        "180 mm",
        "25 deg",
        "20 mm",
        "--json",
    )
    assert code == 0, err
    summary = json.loads(out)
    prediction = summary["prediction"]
    assert prediction["interval_95"][0] < prediction["c3"] < prediction["interval_95"][1]
    assert summary["left_out_constant"] == ["braid_angle"]  # every preset is braided at 25 deg
    for name in (
        "c3_vs_length.png",
        "c3_vs_angle.png",
        "c3_vs_diameter.png",
        "c3_combined.png",
        "c3_regression.json",
    ):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.parametrize(
    "argv, parts",
    [
        (
            ["fit", "quasi-static", "{bad}", "--preset", TRUTH, "--out", "{out}"],
            ["bad.csv", "no contraction column"],
        ),
        (
            ["fit", "quasi-static", "{free}", "--preset", TRUTH, "--out", "{folder}/fit.txt"],
            ["must name a .toml file"],
        ),
        (
            ["fit", "quasi-static", "{free}", "--preset", "pam-23mm-linear", "--out", "{out}"],
            ["has a linear tube"],
        ),
        (
            ["fit", "quasi-static", "{folder}/none.csv", "--preset", TRUTH, "--out", "{out}"],
            ["none.csv: no such file"],
        ),
        (["fit", "dynamic", "{free}", "--preset", TRUTH, "--out", "{out}"], ["free.csv: no time column"]),
        (
            ["fit", "dynamic", "{square}", "--preset", TRUTH, "--out", "{out}", "--parameters", "c,zeta"],
            ["'zeta' is not a dynamic parameter"],
        ),
        (["fit", "c3", TRUTH, "ham-a12-full", "--out", "{folder}/c3"], ["at least 3 fitted actuators"]),
        (
            [
                "fit",
                "c3",
                TRUTH,
                "ham-a12-full",
                "ham-a15-full",
                "--out",
                "{folder}/c3",
                "--predict",
                "1 kg",
                "2 deg",
                "3 mm",
            ],
            ["--predict L0", "not a length"],
        ),
        (["compare", "{bad}", "--preset", TRUTH, "--out", "{folder}/cmp-bad"], ["bad.csv"]),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(
    capsys: pytest.CaptureFixture[str],
    measured: dict[str, Path],
    argv: list[str],
    parts: list[str],
) -> None:
    folder = measured["folder"]
    bad = folder / "bad.csv"
    bad.write_text("pressure [kPa]\n1\n", encoding="utf-8")
    out = folder / "never.toml"
    names = {"bad": bad, "out": out, "free": measured["free"], "square": measured["square"], "folder": folder}
    code, stdout, stderr = run(capsys, *[a.format(**names) for a in argv])
    assert_bad_input(code, stdout, stderr, *parts)
    assert not out.exists()
    assert not (folder / "cmp-bad").exists()


def test_bad_data_file_in_a_real_process_has_no_traceback(measured: dict[str, Path]) -> None:
    bad = measured["folder"] / "nan.csv"
    bad.write_text("pressure [kPa],contraction [mm]\n1,1\n2,nan\n", encoding="utf-8")
    result = famsim_subprocess(
        "fit", "quasi-static", str(bad), "--preset", TRUTH, "--out", "x.toml", cwd=measured["folder"]
    )
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.strip() == (
        "famsim: error: " + str(bad) + ", row 2, column 'contraction [mm]': 'nan' is "
        "not finite; remove the row or fill in the value"
    )


def test_famsims_own_validate_output_is_fit_input(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """free_contraction.csv (Pa, m, a branch column) from ``famsim validate`` fits back to its preset."""
    code, _, err = run(
        capsys, "validate", "ham-a12-full", "--out", str(tmp_path), "--duration", "1 s", "--no-figures"
    )
    assert code == 0, err
    code, out, err = run(
        capsys,
        "fit",
        "quasi-static",
        str(tmp_path / "free_contraction.csv"),
        "--preset",
        "ham-a12-full",
        "--out",
        str(tmp_path / "back.toml"),
        "--json",
    )
    assert code == 0, err
    truth = load_plant("ham-a12-full").tube
    estimates = json.loads(out)["estimates"]
    assert estimates["c3"]["value"] == pytest.approx(truth.c3, rel=1e-4)
    assert estimates["c1"]["value"] == pytest.approx(truth.c1, rel=1e-3)
    code, out, err = run(
        capsys,
        "compare",
        str(tmp_path / "square_1Hz.csv"),
        "--preset",
        "ham-a12-full",
        "--out",
        str(tmp_path / "self"),
        "--json",
        "--no-figures",
    )
    assert code == 0, err
    assert json.loads(out)["dynamic"]["overall"]["max_abs_percent"] < 0.01  # the model against itself


def test_fit_quasi_static_with_mullins_writes_a_mullins_table(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from famsim.data import QuasiStaticData
    from famsim.identify import quasi_static_contractions
    from famsim.params import MullinsParameters

    truth = load_plant(TRUTH).replace(mullins=MullinsParameters(2.0, 1e4, 0.1, 0.0))
    up = np.linspace(0.0, truth.fluid.rated_pressure, 12)
    cycle = np.concatenate([up, up[::-1][1:]])
    pressure = np.concatenate([0.6 * cycle, cycle, cycle])
    rising = np.concatenate([[True], np.diff(pressure) > 0])
    blank = QuasiStaticData("cycles", pressure, np.zeros_like(pressure), np.zeros_like(pressure), rising)
    x = quasi_static_contractions(truth, [blank]) + np.random.default_rng(4).normal(0, 5e-5, pressure.size)
    write_csv(tmp_path / "cycles.csv", {"pressure [kPa]": pressure / 1e3, "contraction [mm]": x * 1e3})
    code, out, err = run(
        capsys,
        "fit",
        "quasi-static",
        str(tmp_path / "cycles.csv"),
        "--preset",
        TRUTH,
        "--mullins",
        "--out",
        str(tmp_path / "worn.toml"),
    )
    assert code == 0, err
    assert "\n  r = " in out
    fitted = load_plant(tmp_path / "worn.toml")
    assert fitted.mullins.enabled and fitted.mullins.ratio == pytest.approx(2.0, rel=0.05)
    assert fitted.mullins.prior_contraction == pytest.approx(x.max(), abs=3e-4)
    code, out, err = run(capsys, "show", str(tmp_path / "worn.toml"))
    assert code == 0 and "[mullins]" in out


def test_fit_one_muscle_of_a_rig(capsys: pytest.CaptureFixture[str], measured: dict[str, Path]) -> None:
    """joint-pam-23mm's muscles are pam-23mm-full: fitting its flexor to that muscle's own
    free contraction recovers the preset's tube constants, and writes a muscle preset."""
    truth = load_plant(TRUTH)
    out = measured["folder"] / "flexor.toml"
    code, stdout, err = run(
        capsys,
        "fit",
        "quasi-static",
        str(measured["free"]),
        "--preset",
        "joint-pam-23mm",
        "--muscle",
        "flexor",
        "--out",
        str(out),
        "--json",
    )
    assert code == 0, err
    summary = json.loads(stdout)
    for name, value in (("c1", truth.tube.c1), ("c3", truth.tube.c3)):
        estimate = summary["estimates"][name]
        assert abs(estimate["value"] - value) <= 4 * estimate["standard_error"], (name, estimate)
    fitted = load_plant(out)
    assert fitted.geometry == truth.geometry  # the flexor's own preset, written back fitted
    assert_bad_input(
        *run(
            capsys,
            "fit",
            "quasi-static",
            str(measured["free"]),
            "--preset",
            "joint-pam-23mm",
            "--out",
            str(measured["folder"] / "x.toml"),
        ),
        "is a rig",
        "--muscle flexor",
    )
    assert_bad_input(
        *run(
            capsys,
            "fit",
            "quasi-static",
            str(measured["free"]),
            "--preset",
            TRUTH,
            "--muscle",
            "flexor",
            "--out",
            str(measured["folder"] / "y.toml"),
        ),
        "not a rig",
    )
