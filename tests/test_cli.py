"""The ``famsim`` command line: presets, show, validate, and the bad-input contract.

Contract: ``famsim presets`` lists the presets; ``famsim show PRESET --json`` prints the
resolved parameters in SI units as one JSON object with the derived b, n, theta0 and
max_stroke; ``famsim validate PRESET --out DIR`` writes the free-contraction and three
square-wave CSV files, a PNG for each and summary.json. Bad input exits with status 2 and
a one-line message, no traceback.

Most tests call :func:`famsim.cli.main` in-process (the model compiles once per process);
the no-traceback contract is also checked on real subprocesses.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import stat
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import pytest

from famsim.cli import COMPILING_NOTICE, announce_compilation, main
from famsim.config import load_plant
from famsim.quasistatic import max_stroke

PRESETS = (
    "ham-a12-full",
    "ham-a12-linear",
    "ham-a15-full",
    "ham-a15-linear",
    "pam-23mm-full",
    "pam-23mm-linear",
    "pam-39mm-full",
    "pam-39mm-linear",
    "festo-dmsp-10",
    "festo-dmsp-20",
    "festo-dmsp-40",
)
SQUARE_WAVE_FILES = ("square_0.5Hz", "square_1Hz", "square_2Hz")
SQUARE_WAVE_HEADER = ["time [s]", "command [V]", "pressure [Pa]", "contraction [m]"]
FREE_CONTRACTION_HEADER = ["pressure [Pa]", "contraction [m]", "branch"]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FAST = ("--duration", "1 s")


# ---- helpers ------------------------------------------------------------------------------


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """``famsim ARGV`` in-process: exit status, stdout, stderr."""
    code = main(list(argv))
    captured = capsys.readouterr()
    # the one-time compilation notice depends on the machine's cache, not on the command
    err = "".join(
        line for line in captured.err.splitlines(keepends=True) if line.rstrip() != COMPILING_NOTICE
    )
    return code, captured.out, err


def test_compilation_is_announced_only_for_a_cold_cache(monkeypatch, tmp_path, capsys) -> None:  # noqa: ANN001
    from famsim import _jit

    monkeypatch.setattr(_jit, "cache_folder", lambda: str(tmp_path / "empty"))
    announce_compilation()
    assert capsys.readouterr().err.strip() == COMPILING_NOTICE
    warm = tmp_path / "warm"
    (warm / "sub").mkdir(parents=True)
    (warm / "sub" / "x.nbi").write_bytes(b"")
    monkeypatch.setattr(_jit, "cache_folder", lambda: str(warm))
    announce_compilation()
    assert capsys.readouterr().err == ""


def assert_bad_input(code: int, out: str, err: str, *parts: str) -> str:
    """Status 2, nothing on stdout, one line on stderr that names ``parts``."""
    assert code == 2, (code, err)
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("famsim: error: "), err
    assert "Traceback" not in err
    for part in parts:
        assert part in lines[0], f"{part!r} not in {lines[0]!r}"
    return lines[0]


def read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open(newline="", encoding="utf-8") as stream:
        rows = list(csv.reader(stream))
    return rows[0], rows[1:]


def preset_text(name: str) -> str:
    return (resources.files("famsim") / "presets" / f"{name}.toml").read_text(encoding="utf-8")


def famsim_subprocess(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "famsim.cli", *argv], capture_output=True, text=True, cwd=cwd, timeout=120
    )


@pytest.fixture(scope="module")
def pam_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, str]:
    """One 1 s validate run of pam-23mm-linear with figures: (folder, status, stdout)."""
    out = tmp_path_factory.mktemp("validate") / "pam23"
    stdout = io.StringIO()  # capsys is function-scoped; capture this run's stdout by hand
    with contextlib.redirect_stdout(stdout):
        code = main(["validate", "pam-23mm-linear", "--out", str(out), *FAST])
    return out, code, stdout.getvalue()


# ---- presets ------------------------------------------------------------------------------


def test_presets_lists_all_with_descriptions(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "presets")
    assert code == 0 and err == ""
    lines = out.strip().splitlines()
    muscles, rigs = (
        lines[: len(PRESETS)],
        lines[len(PRESETS) :],
    )  # the joint rigs follow the muscles (issue 10)
    assert [line.split()[0] for line in muscles] == sorted(PRESETS)
    for line in muscles:
        name = line.split()[0]
        assert line[len(name) :].strip() == load_plant(name).description
    from famsim.rigs.antagonist_file import load_rig, rig_names

    assert [line.split()[0] for line in rigs] == rig_names()
    for line in rigs:
        name = line.split()[0]
        assert line[len(name) :].strip() == load_rig(name).description


# ---- show ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name, stroke", [("pam-23mm-linear", 0.034), ("ham-a12-full", 0.0323)])
def test_show_json_is_one_object_in_si_with_the_derived_quantities(
    capsys: pytest.CaptureFixture[str],
    name: str,
    stroke: float,
) -> None:
    code, out, err = run(capsys, "show", name, "--json")
    assert code == 0 and err == ""
    data = json.loads(out)  # the whole of stdout is one JSON object
    assert isinstance(data, dict)
    assert data["name"] == name
    plant = load_plant(name)
    derived = data["derived"]
    assert {"b", "n", "theta0", "max_stroke"} <= set(derived)
    L0, D0, b = data["geometry"]["relaxed_length"], data["geometry"]["relaxed_diameter"], derived["b"]
    assert L0 == pytest.approx(plant.geometry.relaxed_length)
    assert b == pytest.approx(plant.geometry.braid_length)
    assert derived["theta0"] == pytest.approx(math.acos(L0 / b))
    assert derived["theta0"] == pytest.approx(math.radians(25.0))  # both presets: braid_angle = "25 deg"
    assert derived["n"] == pytest.approx(b * math.sin(derived["theta0"]) / (math.pi * D0))
    assert derived["max_stroke"] == pytest.approx(max_stroke(plant.compiled(), plant.fluid.rated_pressure))
    # the presets were tuned to these free contractions at the rated pressure (see their headers)
    assert derived["max_stroke"] == pytest.approx(stroke, rel=1e-3)
    assert 0.0 < derived["max_stroke"] < derived["contraction_limit"]


def test_show_json_values_are_si(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "show", "pam-23mm-linear", "--json")
    data = json.loads(out)
    assert code == 0
    assert data["geometry"]["relaxed_length"] == pytest.approx(0.150)  # "150 mm"
    assert data["geometry"]["relaxed_diameter"] == pytest.approx(0.023)  # "23 mm"
    assert data["geometry"]["relaxed_braid_angle"] == pytest.approx(math.radians(25.0))
    assert data["dead_volume"] == pytest.approx(10e-6)  # "10 cm^3"
    assert data["fluid"]["supply_pressure"] == pytest.approx(620e3)  # "620 kPa"
    assert data["valve"]["flow_gain"] == pytest.approx(0.21e-3)  # "0.21 g/(s*V)"
    assert data["fluid"]["kind"] == "pneumatic" and data["tube"]["model"] == "linear"


def test_show_prints_the_derived_quantities_and_the_tables(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "show", "ham-a12-full")
    assert code == 0 and err == ""
    first = out.splitlines()[0]
    assert first.startswith("ham-a12-full") and load_plant("ham-a12-full").description in first
    assert "braid length b" in out and "209.642 mm" in out  # 190 mm / cos(25 deg)
    assert "braid angle theta0" in out and "25.000 deg" in out
    assert "max stroke" in out and "32.300 mm" in out
    for section in ("tube", "friction", "braid", "fluid", "valve", "load"):
        assert f"[{section}]" in out
    assert "supply_pressure = 7000000.0" in out


def test_show_of_a_toml_path(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    text = preset_text("pam-23mm-linear")
    text = text.replace('name = "pam-23mm-linear"\n', "").replace(
        'relaxed_length = "150 mm"', 'relaxed_length = "160 mm"'
    )
    path = tmp_path / "longer-muscle.toml"
    path.write_text(text, encoding="utf-8")
    code, out, err = run(capsys, "show", str(path), "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert data["name"] == "longer-muscle"  # no [preset] name: the file's stem
    assert data["geometry"]["relaxed_length"] == pytest.approx(0.160)
    assert data["derived"]["b"] == pytest.approx(0.160 / math.cos(math.radians(25.0)))


# ---- validate -----------------------------------------------------------------------------


def test_validate_succeeds_and_reports(pam_run: tuple[Path, int, str]) -> None:
    out, code, stdout = pam_run
    assert code == 0
    assert "pam-23mm-linear: max stroke 34.000 mm" in stdout
    for frequency in ("0.5 Hz", "1 Hz", "2 Hz"):
        assert f"{frequency} square wave: completed" in stdout
    assert "wrote 9 files" in stdout


def test_validate_free_contraction_csv(pam_run: tuple[Path, int, str]) -> None:
    out = pam_run[0]
    header, rows = read_csv(out / "free_contraction.csv")
    assert header == FREE_CONTRACTION_HEADER
    assert rows
    branches = [row[2] for row in rows]
    assert set(branches) == {"pressurizing", "depressurizing"}
    pressures = [float(row[0]) for row in rows]
    contractions = [float(row[1]) for row in rows]
    assert all(math.isfinite(v) for v in pressures + contractions)
    assert min(pressures) == pytest.approx(0.0, abs=1e-9)
    assert max(pressures) == pytest.approx(620e3)
    pressurizing = [c for c, branch in zip(contractions, branches) if branch == "pressurizing"]
    assert max(pressurizing) == pytest.approx(0.034, rel=1e-3)  # the max stroke
    assert min(contractions) >= 0.0


@pytest.mark.parametrize("stem", SQUARE_WAVE_FILES)
def test_validate_square_wave_csv(pam_run: tuple[Path, int, str], stem: str) -> None:
    header, rows = read_csv(pam_run[0] / f"{stem}.csv")
    assert header == SQUARE_WAVE_HEADER
    values = [[float(v) for v in row] for row in rows]
    assert all(math.isfinite(v) for row in values for v in row)
    time = [row[0] for row in values]
    assert len(time) == 1001  # 1 s at the default 1 ms record period, both ends
    assert time[0] == 0.0 and time[-1] == pytest.approx(1.0)
    assert all(b > a for a, b in zip(time, time[1:]))
    # +max_command (filling) for the first half of each period, then -max_command; a row's
    # command is the sample held from its time on, sampled at mid-interval (1 ms period)
    frequency = float(stem.removeprefix("square_").removesuffix("Hz"))
    for t, command, _, _ in values[:-1]:
        phase = ((t + 0.5e-3) * frequency) % 1.0
        assert command == (10.0 if phase < 0.5 else -10.0), (t, command)
    assert values[-1][1] in (10.0, -10.0)
    assert max(row[2] for row in values) > 0.0  # the chamber was pressurized
    assert all(row[3] >= 0.0 for row in values)  # hard stop at the relaxed length


def test_validate_writes_a_png_for_each_csv_and_a_summary(pam_run: tuple[Path, int, str]) -> None:
    out = pam_run[0]
    for stem in ("free_contraction", *SQUARE_WAVE_FILES):
        png = out / f"{stem}.png"
        assert png.is_file()
        assert png.read_bytes()[:8] == PNG_SIGNATURE
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["preset"] == "pam-23mm-linear"
    assert summary["max_stroke_m"] == pytest.approx(0.034, rel=1e-3)
    assert summary["settings"]["duration_s"] == pytest.approx(1.0)
    assert [wave["frequency_hz"] for wave in summary["square_waves"]] == [0.5, 1.0, 2.0]
    assert all(wave["status"] == "success" for wave in summary["square_waves"])
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["free_contraction.csv", "free_contraction.png", "summary.json"]
        + [f"{s}.{e}" for s in SQUARE_WAVE_FILES for e in ("csv", "png")]
    )  # no temporary files left


def test_validate_no_figures_hydraulic_with_options(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "ham"
    code, stdout, err = run(
        capsys,
        "validate",
        "ham-a12-full",
        "--out",
        str(out),
        "--duration",
        "500 ms",
        "--amplitude",
        "5 V",
        "--record-period",
        "2 ms",
        "--no-figures",
    )
    assert code == 0, err
    assert not list(out.glob("*.png"))
    assert (out / "summary.json").is_file() and (out / "free_contraction.csv").is_file()
    for stem in SQUARE_WAVE_FILES:
        header, rows = read_csv(out / f"{stem}.csv")
        assert header == SQUARE_WAVE_HEADER
        time = [float(row[0]) for row in rows]
        assert len(time) == 251  # 0.5 s every 2 ms
        assert time[1] - time[0] == pytest.approx(2e-3)
        assert {float(row[1]) for row in rows} <= {5.0, -5.0}
        assert all(math.isfinite(float(v)) for row in rows for v in row)
    assert "wrote 5 files" in stdout


def test_validate_of_a_toml_path(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "copy.toml"
    path.write_text(
        preset_text("pam-23mm-linear").replace('name = "pam-23mm-linear"', 'name = "my-copy"'),
        encoding="utf-8",
    )
    out = tmp_path / "run"
    code, stdout, err = run(
        capsys, "validate", str(path), "--out", str(out), "--duration", "200 ms", "--no-figures"
    )
    assert code == 0, err
    assert stdout.startswith("my-copy: max stroke 34.000 mm")
    assert json.loads((out / "summary.json").read_text(encoding="utf-8"))["preset"] == "my-copy"


def test_validate_outputs_follow_the_umask(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "perm"
    previous = os.umask(0o022)
    try:
        code, _, err = run(
            capsys, "validate", "pam-23mm-linear", "--out", str(out), "--duration", "100 ms", "--no-figures"
        )
    finally:
        os.umask(previous)
    assert code == 0, err
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()}
    assert modes and all(mode == 0o644 for mode in modes.values()), {k: oct(v) for k, v in modes.items()}


# ---- bad input: status 2, one line ---------------------------------------------------------


def test_unknown_preset(capsys: pytest.CaptureFixture[str]) -> None:
    assert_bad_input(*run(capsys, "show", "ham-a12-ful"), "'ham-a12-ful'", "did you mean `ham-a12-full`")


def test_missing_toml_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "absent.toml"
    assert_bad_input(
        *run(capsys, "validate", str(path), "--out", str(tmp_path / "o")), str(path), "no such file"
    )
    assert not (tmp_path / "o").exists()


def test_bad_toml_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("[geometry\nrelaxed_length = 150 mm\n", encoding="utf-8")
    assert_bad_input(*run(capsys, "show", str(path)), str(path), "not valid TOML")


def test_invalid_value_in_a_toml_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "wide.toml"
    path.write_text(preset_text("pam-23mm-linear").replace('"25 deg"', '"60 deg"'), encoding="utf-8")
    assert_bad_input(*run(capsys, "show", str(path), "--json"), str(path), "60.00 deg", "54.74 deg")


@pytest.mark.parametrize(
    "option, value, parts",
    [
        ("--step", "1 kg", ("--step", "'1 kg'", "not a time")),
        ("--duration", "ten seconds", ("--duration", "'ten seconds'", "cannot read")),
        ("--duration", "0 s", ("--duration", "at least one command period")),
        ("--duration", "inf s", ("--duration", "not finite")),
        ("--amplitude", "20 V", ("--amplitude", "20 V", "max_command", "10 V")),
        ("--amplitude", "-1 V", ("--amplitude", "positive")),
        ("--amplitude", "5", ("--amplitude", "'5'", "not a voltage")),
        ("--record-period", "0.25 ms", ("--record-period", "whole multiple")),
    ],
)
def test_bad_validate_option(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, option: str, value: str, parts: tuple[str, ...]
) -> None:
    out = tmp_path / "o"
    assert_bad_input(*run(capsys, "validate", "pam-23mm-linear", "--out", str(out), option, value), *parts)
    assert not out.exists()  # refused before anything is run or written


def test_command_period_not_a_multiple_of_the_step(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "o"
    assert_bad_input(
        *run(
            capsys,
            "validate",
            "pam-23mm-linear",
            "--out",
            str(out),
            "--step",
            "0.3 ms",
            "--command-period",
            "1 ms",
        ),
        "--command-period",
        "whole multiple",
        "0.0003 s",
    )
    assert not out.exists()


def test_missing_out(capsys: pytest.CaptureFixture[str]) -> None:
    assert_bad_input(*run(capsys, "validate", "pam-23mm-linear"), "--out", "required")


def test_unknown_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    assert_bad_input(*run(capsys, "simulate", "pam-23mm-linear"), "invalid choice", "'simulate'", "validate")


def test_no_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    assert_bad_input(*run(capsys), "required")


def test_unknown_option(capsys: pytest.CaptureFixture[str]) -> None:
    assert_bad_input(*run(capsys, "show", "pam-23mm-linear", "--yaml"), "--yaml")


def test_duration_shorter_than_a_command_period(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert_bad_input(
        *run(
            capsys,
            "validate",
            "pam-23mm-linear",
            "--out",
            str(tmp_path / "o"),
            "--duration",
            "0.1 ms",
            "--no-figures",
        ),
        "--duration",
    )


def test_out_is_an_existing_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    target = tmp_path / "taken"
    target.write_text("not a folder\n", encoding="utf-8")
    assert_bad_input(
        *run(
            capsys,
            "validate",
            "pam-23mm-linear",
            "--out",
            str(target),
            "--duration",
            "100 ms",
            "--no-figures",
        ),
        str(target),
    )


def _not_utf8(tmp_path: Path) -> Path:
    path = tmp_path / "latin1.toml"
    path.write_bytes(
        preset_text("pam-23mm-linear").replace("Latex-like", "Latex-\xe4hnlich").encode("latin-1")
    )
    return path


def _list_as_model(tmp_path: Path) -> Path:
    path = tmp_path / "list-model.toml"
    path.write_text(
        preset_text("pam-23mm-linear").replace(
            'model = "linear"\nstiffness', 'model = ["linear"]\nstiffness'
        ),
        encoding="utf-8",
    )
    return path


def _too_many_disturbance_points(tmp_path: Path) -> Path:
    path = tmp_path / "disturbed.toml"
    times = ", ".join(f'"{i} s"' for i in range(33))
    tensions = ", ".join('"1 N"' for _ in range(33))
    path.write_text(
        preset_text("pam-23mm-linear").replace(
            'mounting = "horizontal"',
            f'mounting = "horizontal"\ndisturbance_times = [{times}]\ndisturbance_tensions = [{tensions}]',
        ),
        encoding="utf-8",
    )
    return path


@pytest.mark.parametrize("make_file", [_not_utf8, _list_as_model, _too_many_disturbance_points])
def test_bad_file_is_reported_without_traceback(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, make_file
) -> None:  # noqa: ANN001
    path = make_file(tmp_path)
    assert "pam-23mm-linear" in path.read_text(encoding="latin-1")  # the helper wrote a whole preset
    tomllib.loads(path.read_bytes().decode("latin-1"))  # and valid TOML
    assert_bad_input(*run(capsys, "show", str(path), "--json"), str(path))


# ---- real processes: the console script and the no-traceback contract ----------------------


def test_console_script_lists_the_presets(tmp_path: Path) -> None:
    script = Path(sys.executable).parent / "famsim"
    if not script.exists():
        pytest.skip("famsim console script not installed next to this interpreter")
    result = subprocess.run(
        [str(script), "presets"], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert result.returncode == 0, result.stderr
    from famsim.rigs.antagonist_file import rig_names

    # the eight muscle presets as before, then the joint rigs (issue 10)
    assert [line.split()[0] for line in result.stdout.strip().splitlines()] == sorted(PRESETS) + rig_names()


@pytest.mark.parametrize("case", ["unknown-preset", "bad-toml", "bad-step", "unknown-subcommand"])
def test_bad_input_in_a_real_process_is_one_line_and_status_2(tmp_path: Path, case: str) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text('[geometry]\nrelaxed_length = "150 mm\n', encoding="utf-8")
    argv = {
        "unknown-preset": ["show", "ham-a12-ful", "--json"],
        "bad-toml": ["show", str(broken)],
        "bad-step": ["validate", "pam-23mm-linear", "--out", str(tmp_path / "o"), "--step", "1 kg"],
        "unknown-subcommand": ["frobnicate"],
    }[case]
    result = famsim_subprocess(*argv, cwd=tmp_path)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert result.stderr.startswith("famsim: error: ")
    assert result.stdout == ""


def test_duration_that_is_not_a_whole_number_of_command_periods_is_refused(capsys, tmp_path: Path) -> None:  # noqa: ANN001
    """1.5 ms of 1 ms commands would silently run 2 ms."""
    assert_bad_input(
        *run(
            capsys,
            "validate",
            "pam-23mm-linear",
            "--out",
            str(tmp_path / "o"),
            "--duration",
            "1.5 ms",
            "--no-figures",
        ),
        "--duration",
        "whole multiple",
    )
    assert not (tmp_path / "o").exists()


def test_python_m_famsim_cli_reports_a_usage_error_of_a_submodule_as_one_line(tmp_path: Path) -> None:
    """``python -m famsim.cli`` runs cli.py as ``__main__``; a usage error raised by a module
    that imports ``famsim.cli`` by name (the stand commands) must still be a one-line exit 2,
    not an internal error (it was exit 70, its UsageError a second copy's class)."""
    done = famsim_subprocess(
        "stand", "run", "pam-case-study-1", "--device", "tcp://127.0.0.1:9870", "--out", "x", cwd=tmp_path
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("famsim: error:") and "UDP" in lines[0], done.stderr
    assert not (tmp_path / "x").exists()
