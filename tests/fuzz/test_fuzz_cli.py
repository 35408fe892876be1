"""Property-based tests of the command line's contract (issue 16): generated presets,
experiment and sweep files, journals, measurement files and command lines, corrupted and
valid, run in-process through :func:`famsim.cli.main`. Every one must end in success, or in
exit status 2 with exactly one ``famsim: error:`` line, no traceback, and nothing written.

Runs are kept tiny: the work limit is lowered (``FAMSIM_MAX_STEPS``) so that anything
larger is refused by the limit itself, which is part of what is tested. The examples are
derandomized (the same in every CI run); ``FAMSIM_FUZZ_EXAMPLES=2000`` runs a bigger local
fuzz with fresh random inputs.
"""

from __future__ import annotations

import os
import shutil
import tomllib
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests.fuzz.contract import assert_contract, files_under, run_cli
from tests.fuzz.strategies import measurement_files, mutate_document, quantities, toml_text, values

HERE = Path(__file__).parent
BIG = int(os.environ.get("FAMSIM_FUZZ_EXAMPLES", "0"))


def examples(small: int) -> settings:
    return settings(
        max_examples=BIG or small,
        deadline=None,
        derandomize=not BIG,
        database=None,
        suppress_health_check=[
            HealthCheck.function_scoped_fixture,
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
        ],
    )


@pytest.fixture
def work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("FAMSIM_MAX_STEPS", "3e4")
    shutil.copy(HERE / "tiny.toml", tmp_path / "tiny.toml")
    return tmp_path


def _fresh(work: Path, name: str) -> Path:
    folder = work / name
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir()
    shutil.copy(work / "tiny.toml", folder / "tiny.toml")
    return folder


def check(argv: list[str], folder: Path, inputs: set[Path] | None = None) -> None:
    before = files_under(folder) if inputs is None else inputs
    outcome = run_cli(argv, folder)
    assert_contract(outcome, files_under(folder) - before)


PRESET = tomllib.loads(
    (resources.files("famsim") / "presets" / "pam-23mm-full.toml").read_text(encoding="utf-8")
)
EXPERIMENT = tomllib.loads((HERE / "tiny.toml").read_text())
SWEEP = {
    "sweep": {
        "name": "fuzz",
        "experiment": "tiny.toml",
        "trajectory": "move",
        "laws": ["smc"],
        "samples": 2,
        "seed": 3,
    },
    "vary": [{"field": "plant.load.moving_mass", "relative": 0.2}],
    "scenarios": [
        {"name": "stuck", "faults": [{"kind": "stuck-valve", "start": "0.05 s", "duration": "0.05 s"}]}
    ],
}


@examples(60)
@given(data=st.data())
def test_generated_presets(work: Path, data: st.DataObject) -> None:
    folder = _fresh(work, "preset")
    document = mutate_document(PRESET, data.draw)
    (folder / "p.toml").write_text(toml_text(document))
    check(["show", "p.toml", "--json"], folder)
    check(["validate", "p.toml", "--out", "v", "--duration", "0.1 s", "--no-figures"], folder)


@examples(40)
@given(data=st.data())
def test_generated_experiment_files(work: Path, data: st.DataObject) -> None:
    folder = _fresh(work, "experiment")
    (folder / "e.toml").write_text(toml_text(mutate_document(EXPERIMENT, data.draw)))
    check(["run", "e.toml", "--out", "o", "--no-figures"], folder)


@examples(40)
@given(data=st.data())
def test_generated_sweep_files(work: Path, data: st.DataObject) -> None:
    folder = _fresh(work, "sweep")
    (folder / "s.toml").write_text(toml_text(mutate_document(SWEEP, data.draw)))
    check(["sweep", "s.toml", "--out", "o", "--no-figures", "--workers", "1"], folder)


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("journal")
    shutil.copy(HERE / "tiny.toml", folder / "tiny.toml")
    (folder / "s.toml").write_text(toml_text(SWEEP))
    outcome = run_cli(["sweep", "s.toml", "--out", "o", "--no-figures", "--workers", "1"], folder)
    assert outcome.code == 0, outcome.err
    return folder


@examples(40)
@given(data=st.data())
def test_corrupted_journals(work: Path, finished_sweep: Path, data: st.DataObject) -> None:
    folder = _fresh(work, "journal")
    shutil.copy(finished_sweep / "s.toml", folder / "s.toml")
    (folder / "o").mkdir()
    lines = (finished_sweep / "o" / "journal.jsonl").read_bytes().splitlines(keepends=True)
    action = data.draw(st.sampled_from(["cut", "flip", "line", "drop", "swap"]))
    if action == "cut":
        text = b"".join(lines)
        text = text[: data.draw(st.integers(0, len(text)))]
    elif action == "flip":
        text = bytearray(b"".join(lines))
        at = data.draw(st.integers(0, len(text) - 1))
        text[at] = data.draw(st.integers(0, 255))
        text = bytes(text)
    elif action == "line":
        at = data.draw(st.integers(0, len(lines)))
        lines.insert(
            at,
            data.draw(
                st.sampled_from(
                    [b'{"foo":1}\n', b"[1,2]\n", b"42\n", b"\n", b'{"run_id":1}\n', b"\xff\xfe\n"]
                )
            ),
        )
        text = b"".join(lines)
    elif action == "drop":
        del lines[data.draw(st.integers(0, len(lines) - 1))]
        text = b"".join(lines)
    else:
        lines = lines[:1] + list(reversed(lines[1:]))
        text = b"".join(lines)
    (folder / "o" / "journal.jsonl").write_bytes(text)
    before = files_under(folder)
    outcome = run_cli(["sweep", "s.toml", "--out", "o", "--no-figures", "--workers", "1"], folder)
    assert_contract(outcome, files_under(folder) - before - {Path("o/journal.lock")})
    if outcome.code == 2:
        assert (folder / "o" / "journal.jsonl").read_bytes() == text  # a refused journal is left as it was


@examples(60)
@given(text=measurement_files(), command=st.sampled_from(["compare", "fit quasi-static", "fit dynamic"]))
def test_generated_measurement_files(work: Path, text: str, command: str) -> None:
    folder = _fresh(work, "data")
    (folder / "m.csv").write_text(text, encoding="utf-8", errors="surrogatepass")
    argv = {
        "compare": ["compare", "m.csv", "--out", "c", "--no-figures"],
        "fit quasi-static": ["fit", "quasi-static", "m.csv", "--out", "f.toml"],
        "fit dynamic": ["fit", "dynamic", "m.csv", "--out", "f.toml"],
    }[command]
    check(argv + ["--preset", "pam-23mm-linear"], folder)


TOKENS = st.one_of(
    st.sampled_from(
        [
            "presets",
            "show",
            "validate",
            "run",
            "sweep",
            "fit",
            "c3",
            "quasi-static",
            "dynamic",
            "compare",
            "experiments",
            "reproduce",
            "--json",
            "--out",
            "--duration",
            "--step",
            "--command-period",
            "--record-period",
            "--amplitude",
            "--no-figures",
            "--preset",
            "--experiments",
            "--scheduler",
            "--workers",
            "--restart",
            "--muscle",
            "--parameters",
            "--predict",
            "--paths",
            "--stiffness",
            "--mullins",
            "--fit-geometry",
            "pam-23mm-linear",
            "ham-a12-full",
            "festo-dmsp-20",
            "tiny.toml",
            "pam-case-study-1",
            "out",
            "",
            "-",
            "--",
            "file",
            "file/sub",
            "/proc/x",
            "a" * 300,
            "1 s",
            "0.1 s",
            "1e9 s",
            "1e-12 s",
            "0.2 ms",
            "10 V",
            "-1 V",
            "tcp://127.0.0.1:9",
            "0",
            "-3",
            "flexor",
        ]
    ),
    quantities,
    st.text(max_size=8),
)


COMMANDS = st.sampled_from(
    [
        [],
        ["presets"],
        ["show"],
        ["validate"],
        ["run"],
        ["sweep"],
        ["fit", "c3"],
        ["fit", "quasi-static"],
        ["fit", "dynamic"],
        ["compare"],
        ["experiments"],
        ["reproduce"],
        ["fit"],
    ]
)


@examples(100)
@given(command=COMMANDS, rest=st.lists(TOKENS, min_size=0, max_size=7))
def test_generated_command_lines(work: Path, command: list[str], rest: list[str]) -> None:
    argv = command + rest
    folder = _fresh(work, "argv")
    (folder / "file").write_text("a file")
    inputs = files_under(folder)
    outcome = run_cli(argv, folder)
    assert_contract(outcome, None)
    if outcome.code == 2:
        assert files_under(folder) == inputs, sorted(map(str, files_under(folder) - inputs))


@examples(30)
@given(
    duration=st.one_of(quantities, st.sampled_from(["0.05 s", "0.1 s", "1e9 s", "50 ms"])),
    step=st.one_of(quantities, st.sampled_from(["0.1 ms", "0.2 ms", "1e-12 s", "1 ns"])),
    period=st.one_of(st.sampled_from(["1 ms", "2 ms", "10 ms"]), quantities),
    amplitude=st.one_of(st.none(), values.map(str)),
)
def test_generated_validation_options(
    work: Path, duration: str, step: str, period: str, amplitude: str | None
) -> None:
    folder = _fresh(work, "validate")
    argv = [
        "validate",
        "pam-23mm-linear",
        "--out",
        "v",
        "--no-figures",
        "--duration",
        duration,
        "--step",
        step,
    ]
    argv += ["--command-period", period, "--record-period", period]
    if amplitude is not None:
        argv += ["--amplitude", amplitude]
    check(argv, folder)
