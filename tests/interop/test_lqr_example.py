"""The README's worked example: an LQR designed in python-control on famsim's linearisation
of the full PAM 23 mm at mid-stroke, run as the statefeedback law on case study 1's stand,
beside the qSMC. It runs as the README writes it, keeps famsim's command rule, and the
numbers in the README's table are the ones it gives."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

pytest.importorskip("control")

README = Path(__file__).resolve().parents[2] / "README.md"
SECTION = "## In the Python control ecosystem"


def _example_and_table() -> tuple[str, str]:
    text = README.read_text(encoding="utf-8")
    section = text[text.index(SECTION) :]
    section = section[: section.index("\n## ", 1)]
    block = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    table = section[section.index("| law, on `square`") :]
    return block, table


def test_the_readme_lqr_example_runs_keeps_the_command_rule_and_gives_its_numbers():
    block, table = _example_and_table()
    namespace: dict = {}
    exec(compile(block, str(README), "exec"), namespace)  # noqa: S102 - our own documentation
    comparison = namespace["comparison"]
    limits = namespace["LIMITS"]
    rows = {"LQR": "| LQR (python-control `dlqr`) |", "qSMC": "| qSMC (tuned) |"}
    for label, metrics in comparison.items():
        assert limits.violations(metrics) == (0.0, "")  # no chatter at the valve's limits
        row = next(line for line in table.splitlines() if line.startswith(rows[label]))
        for value in (
            f"{metrics['max_abs_error_m'] * 1e6:.3g} µm",
            f"{metrics['rms_error_m'] * 1e6:.3g} µm",
            f"{metrics['saturated_fraction'] * 100:.3g}%",
            f"{metrics['sign_changes_per_s']:.3g} /s",
            f"{metrics['command_variation_V_per_s']:.3g} V/s",
            f"{metrics['command_hf_rms_fraction'] * 100:.3g}% of the limit",
        ):
            assert value in row, (label, value, row)
    # the design is python-control's on famsim's model: a stabilising discrete gain
    model, gain = namespace["model"], namespace["K"]
    assert model.dt == 1e-3 and list(model.state_labels) == ["contraction", "velocity", "pressure", "valve"]
    assert gain.shape == (1, 5)
