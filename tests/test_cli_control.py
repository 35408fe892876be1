"""The control commands: ``famsim experiments``, ``famsim run`` and ``famsim reproduce
--experiments``, with the bad-input contract (status 2, one line, nothing written)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from famsim.cli import COMPILING_NOTICE, main

SMALL = Path(__file__).parent / "experiments" / "small.toml"


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    err = "".join(
        line for line in captured.err.splitlines(keepends=True) if line.rstrip() != COMPILING_NOTICE
    )
    return code, captured.out, err


def test_experiments_lists_the_built_in_files(capsys):
    code, out, _ = run(capsys, "experiments", "--paths")
    assert code == 0
    names = [line.split()[0] for line in out.splitlines() if not line.startswith(" ")]
    # the seed's four and famsim's PAM impedance file (the seed's 9.4), then the joint experiment (issue 10)
    assert names == [
        "ham-impedance",
        "ham-position",
        "pam-case-study-1",
        "pam-case-study-2",
        "pam-impedance",
        "joint-pam",
    ]
    paths = [line.strip() for line in out.splitlines() if line.startswith(" ")]
    assert all(Path(p).is_file() and tomllib.loads(Path(p).read_text()) for p in paths)


def test_run_writes_results_report_and_figures(capsys, tmp_path):
    code, out, err = run(capsys, "run", str(SMALL), "--out", str(tmp_path / "o"))
    assert code == 0, err
    results = json.loads((tmp_path / "o" / "results.json").read_text())
    assert [(r["law"], r["trajectory"], r["gains"]) for r in results] == [
        ("qsmc", "move", "seed"),
        ("qsmc", "move", "tuned"),
        ("qsmc", "step", "seed"),
        ("qsmc", "step", "tuned"),
    ]
    assert (tmp_path / "o" / "report.html").read_text().startswith("<!doctype html>")
    assert "famsim beside the seed" in (tmp_path / "o" / "report.md").read_text()
    assert (tmp_path / "o" / "move_tuned.png").read_bytes()[:4] == b"\x89PNG"
    assert "running small" in err  # progress on standard error


def test_run_of_a_copied_file_with_a_change(capsys, tmp_path):
    """A user copies an experiment and changes its law's gains: same outputs for it."""
    text = SMALL.read_text().replace('free = ["lam", "kp"]', 'free = ["kp"]')
    copy = tmp_path / "mine.toml"
    copy.write_text(text)
    code, _, err = run(capsys, "run", str(copy), "--out", str(tmp_path / "o"), "--no-figures")
    assert code == 0, err
    document = json.loads((tmp_path / "o" / "experiment.json").read_text())
    assert document["document"]["laws"][0]["tuning"]["free"] == ["kp"]
    assert not list((tmp_path / "o").glob("*.png"))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", "no-such-experiment", "--out", "o"], "no such experiment file"),
        (["reproduce", "--experiments", "ham-postion", "--out", "o"], "not a built-in experiment"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err
    assert not (tmp_path / "o").exists()


def test_a_malformed_experiment_file_exits_2_naming_the_field(capsys, tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text(SMALL.read_text().replace('law = "qsmc"', 'law = "qsmx"'))
    code, _, err = run(capsys, "run", str(broken), "--out", str(tmp_path / "o"))
    assert code == 2
    assert "`laws[0].law` ('qsmx') is not a famsim law; did you mean `qsmc`?" in err
    assert not (tmp_path / "o").exists()
