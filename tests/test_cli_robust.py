"""Issue 16, defects 1-11: every input a user can give ends in success or in one line and
exit status 2, before any work and without writing anything; each test here failed before
its fix. The command line runs in-process (:mod:`tests.fuzz.contract`)."""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from tests.fuzz.contract import assert_contract, files_under, run_cli

from famsim.cli import error_line
from famsim.config import ConfigError, parse_plant
from famsim.files import json_text, write_json

HERE = Path(__file__).parent
STAND = HERE / "sweep" / "stand.toml"
QUASI_STATIC = "pressure [kPa],contraction [mm]\n0,0\n200,8\n400,14\n200,10\n0,1\n"


def preset(name: str = "pam-23mm-full") -> str:
    return (resources.files("famsim") / "presets" / f"{name}.toml").read_text(encoding="utf-8")


def refused(argv: list[str], cwd: Path, *words: str) -> str:
    """Run, assert the refusal contract (exit 2, one error line, nothing new in ``cwd``)."""
    before = files_under(cwd)
    outcome = run_cli(argv, cwd)
    assert outcome.code == 2, (outcome.code, outcome.out, outcome.err)
    assert_contract(outcome, files_under(cwd) - before)
    line = outcome.error_lines[0]
    for word in words:
        assert word in line, line
    return line


@pytest.fixture
def work(tmp_path: Path) -> Path:
    (tmp_path / "file").write_text("not a folder")
    (tmp_path / "qs.csv").write_text(QUASI_STATIC)
    (tmp_path / "stand.toml").write_text(STAND.read_text())
    (tmp_path / "sweep.toml").write_text(
        '[sweep]\nname = "tiny"\nexperiment = "stand.toml"\ntrajectory = "move"\nlaws = ["smc"]\n'
    )
    return tmp_path


# ---- 1. an --out that cannot be created ---------------------------------------------------------

COMMANDS_WITH_OUT = {
    "validate": ["validate", "pam-23mm-linear", "--duration", "1 s", "--no-figures"],
    "run": ["run", "stand.toml", "--no-figures"],
    "sweep": ["sweep", "sweep.toml", "--no-figures"],
    "compare": ["compare", "qs.csv", "--preset", "pam-23mm-linear", "--no-figures"],
    "fit c3": ["fit", "c3", "pam-23mm-full", "pam-39mm-full", "ham-a12-full"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS_WITH_OUT))
@pytest.mark.parametrize("out", ["file/sub", "/proc/famsim-test/x", ""])
def test_an_out_that_cannot_be_a_folder_is_refused_before_any_work(
    work: Path, command: str, out: str
) -> None:
    if out.startswith("/proc") and not Path("/proc/self").exists():
        pytest.skip("no /proc here")
    refused(COMMANDS_WITH_OUT[command] + ["--out", out], work, "--out")


@pytest.mark.parametrize("out", ["file/fitted.toml", "/proc/famsim-test/fitted.toml"])
def test_a_fitted_preset_that_cannot_be_written_is_refused_before_the_fit(work: Path, out: str) -> None:
    if out.startswith("/proc") and not Path("/proc/self").exists():
        pytest.skip("no /proc here")
    refused(["fit", "quasi-static", "qs.csv", "--preset", "pam-23mm-linear", "--out", out], work, "--out")


def test_an_empty_out_writes_nothing_into_the_current_folder(work: Path) -> None:
    refused(["validate", "pam-23mm-linear", "--out", "", "--duration", "1 s"], work, "--out is empty")


# ---- 2. unbounded work ------------------------------------------------------------------------


def test_a_command_over_the_work_limit_is_refused_with_the_limit_and_the_fix(work, monkeypatch) -> None:  # noqa: ANN001
    monkeypatch.setenv("FAMSIM_MAX_STEPS", "1e5")
    # 3 square waves of 10 s at 0.1 ms: 3e5 steps
    line = refused(["validate", "pam-23mm-linear", "--out", "v"], work, "3e+05 integrator steps", "1e+05")
    assert "FAMSIM_MAX_STEPS=3" in line


def test_an_experiment_of_many_cycles_is_refused_before_its_tuning(work: Path, monkeypatch) -> None:  # noqa: ANN001
    (work / "long.toml").write_text(STAND.read_text().replace("cycles = 1", "cycles = 2000"))
    # 2000 cycles of 2 s at 0.2 ms: 2e7 steps a run; 2 laws x (6 tuning evaluations + 1 run)
    monkeypatch.setenv("FAMSIM_MAX_STEPS", "1e8")
    refused(
        ["run", "long.toml", "--out", "o"],
        work,
        "2.8e+08 integrator steps",
        "limit of 1e+08",
        "FAMSIM_MAX_STEPS=2.8e+08",
    )


def test_a_bad_limit_variable_is_refused(work: Path, monkeypatch) -> None:  # noqa: ANN001
    monkeypatch.setenv("FAMSIM_MAX_STEPS", "lots")
    refused(["validate", "pam-23mm-linear", "--out", "v"], work, "FAMSIM_MAX_STEPS")


def test_a_recorded_run_with_a_long_sample_period_is_refused_before_the_fit(work: Path) -> None:
    rows = "\n".join(f"{k * 1e8:g},1,0,0" for k in range(5))
    (work / "slow.csv").write_text("time [s],command [V],pressure [Pa],contraction [m]\n" + rows + "\n")
    for argv in (
        ["fit", "dynamic", "slow.csv", "--preset", "pam-23mm-linear", "--out", "f.toml"],
        ["compare", "slow.csv", "--preset", "pam-23mm-linear", "--out", "c"],
    ):
        refused(argv, work, "integrator steps", "over the limit")


def test_memory_over_the_limit_is_refused(work: Path, monkeypatch) -> None:  # noqa: ANN001
    monkeypatch.setenv("FAMSIM_MAX_MEMORY", "1000")
    refused(["validate", "pam-23mm-linear", "--out", "v"], work, "FAMSIM_MAX_MEMORY=")


# ---- 3. a file name longer than the file system allows -----------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["show", "a" * 300],
        ["show", "a" * 300 + ".toml"],
        ["validate", "a" * 300 + ".toml", "--out", "v"],
        ["run", "a" * 300 + ".toml", "--out", "v"],
        ["sweep", "a" * 300 + ".toml", "--out", "v"],
        ["compare", "a" * 300 + ".csv", "--preset", "pam-23mm-linear", "--out", "v"],
        ["validate", "pam-23mm-linear", "--out", "b" * 300],
    ],
    ids=["show", "show-toml", "validate", "run", "sweep", "compare", "out"],
)
def test_a_name_too_long_for_the_file_system_is_one_line(work: Path, argv: list[str]) -> None:
    refused(argv, work)


# ---- 4, 5. measurement files ---------------------------------------------------------------------


@pytest.mark.parametrize("command", ["fit quasi-static", "fit dynamic", "compare"])
def test_a_cell_over_the_csv_field_limit_is_one_line(work: Path, command: str) -> None:
    (work / "big.csv").write_text("pressure [Pa],contraction [m]\n" + "1" * 140_000 + ",0\n")
    argv = {
        "fit quasi-static": ["fit", "quasi-static", "big.csv", "--out", "f.toml"],
        "fit dynamic": ["fit", "dynamic", "big.csv", "--out", "f.toml"],
        "compare": ["compare", "big.csv", "--out", "c"],
    }[command] + ["--preset", "pam-23mm-linear"]
    line = refused(argv, work, "big.csv, line 2", "field limit")
    assert len(line) < 400


@pytest.mark.parametrize(
    ("cells", "words"),
    [
        ("{t:.17g},1,0,0", ("beyond any muscle test",)),  # times near 1e197
        ("{k},1,-1e300,0", ("beyond any muscle test",)),
        ("{k},1,-200000,0", ("below vacuum",)),
    ],
    ids=["time-1e197", "pressure-1e300", "below-vacuum"],
)
def test_implausible_values_in_a_dynamic_file_are_refused(
    work: Path, cells: str, words: tuple[str, ...]
) -> None:
    rows = "\n".join(cells.format(t=1e197 + k * 1e183, k=k * 0.001) for k in range(5))
    (work / "d.csv").write_text("time [s],command [V],pressure [Pa],contraction [m]\n" + rows + "\n")
    refused(["fit", "dynamic", "d.csv", "--preset", "pam-23mm-linear", "--out", "f.toml"], work, *words)


# ---- 9. an error message on one line ---------------------------------------------------------------


def test_an_error_that_spans_lines_is_printed_on_one() -> None:
    assert error_line("Could not open\nParquet input source\n  'x'") == (
        "famsim: error: Could not open Parquet input source 'x'"
    )


def test_a_corrupt_parquet_file_is_one_line(work: Path) -> None:
    (work / "bad.parquet").write_bytes(b"PAR1" + bytes(range(100)) + b"PAR1")
    refused(["compare", "bad.parquet", "--preset", "pam-23mm-linear", "--out", "c"], work, "Parquet")


# ---- 10. JSON is JSON ----------------------------------------------------------------------------------


def _strict(text: str) -> object:
    def refuse(constant: str) -> None:
        raise AssertionError(f"{constant} is not JSON")

    return json.loads(text, parse_constant=refuse)


def test_not_finite_numbers_are_written_as_null(tmp_path: Path) -> None:
    data = {
        "a": math.nan,
        "b": [math.inf, np.float64("nan"), 1.5],
        "c": {"d": -math.inf},
        "e": np.array([np.nan]),
    }
    assert _strict(json_text(data)) == {"a": None, "b": [None, None, 1.5], "c": {"d": None}, "e": [None]}
    write_json(tmp_path / "x.json", data)
    assert _strict((tmp_path / "x.json").read_text())["b"] == [None, None, 1.5]


def test_compare_json_is_strict_json(work: Path) -> None:
    outcome = run_cli(["compare", "qs.csv", "--preset", "pam-23mm-linear", "--out", "c", "--json"], work)
    assert_contract(outcome)
    assert outcome.code == 0
    _strict(outcome.out)
    _strict((work / "c" / "metrics.json").read_text())


# ---- 11. values accepted silently --------------------------------------------------------------------


def _document(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ('braid_angle = "25 deg"', 'braid_angle = "25 %"', "geometry.braid_angle"),
        ('braid_angle = "25 deg"', 'braid_angle = "0.4"', "geometry.braid_angle"),
        ('braid_angle = "25 deg"', 'braid_angle = "0.001 deg"', "geometry.braid_angle"),
        ('relaxed_diameter = "23 mm"', 'relaxed_diameter = "10 m"', "geometry.relaxed_diameter"),
        ("contact_points = 48", "contact_points = 48.5", "friction.contact_points"),
        ("fiber_count = 48", "fiber_count = 0.5", "braid.fiber_count"),
        ("discharge_coefficient = 0.8", "discharge_coefficient = 5", "valve.discharge_coefficient"),
    ],
)
def test_an_impossible_value_is_refused_naming_its_field(old: str, new: str, field: str) -> None:
    text = preset()
    assert old in text
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        parse_plant(_document(text.replace(old, new)), "p.toml")


def test_angles_in_angle_units_are_still_read() -> None:
    for angle, radians in (
        ('"25 deg"', math.radians(25)),
        ('"0.4363 rad"', 0.4363),
        ('"1500 arcmin"', math.radians(25)),
    ):
        plant = parse_plant(_document(preset().replace('braid_angle = "25 deg"', f"braid_angle = {angle}")))
        assert plant.geometry.relaxed_braid_angle == pytest.approx(radians, rel=1e-12)


def test_every_preset_is_still_read() -> None:
    from famsim.config import load_plant, preset_names

    for name in preset_names():
        load_plant(name)


# ---- long runs say so while they run ----------------------------------------------------------------


def test_a_long_command_without_a_progress_bar_reports_while_it_works(
    capsys: pytest.CaptureFixture[str],
) -> None:
    import threading

    from famsim.cli import _Heartbeat

    with _Heartbeat("fitting", 1.0, every=0.001):  # expected to be quick: silent
        threading.Event().wait(0.05)
    assert capsys.readouterr().err == ""
    seen = ""
    with _Heartbeat("fitting", 100.0, every=0.001):
        for _ in range(5000):  # until the first line, however slow the machine
            seen += capsys.readouterr().err
            if seen:
                break
            threading.Event().wait(0.001)
    assert seen.startswith("fitting: ") and "(estimate 100 s)" in seen
