"""The C reference of famsim's closed loop (benchmarks/c_reference) computes what famsim does.

benchmarks/bench_c_reference.py measures famsim against this C program; these tests keep the
reference honest, so that it cannot drift from the model: on 2 s of each benchmark case the
C program's record must match famsim's run (contraction, command and pressure; famsim's
arithmetic is reproduced operation by operation, so they agree to rounding, in practice
exactly). Skipped only when no C compiler is present. No timing here.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "c_reference"))

import c_reference as reference  # noqa: E402

from famsim.signal import SensorSettings  # noqa: E402

pytestmark = pytest.mark.skipif(reference.compiler() is None, reason="no C compiler (cc, gcc or clang)")

SHORT_RUN = 2.0  # [s] of each case's trajectory


@pytest.fixture(scope="module")
def program(tmp_path_factory) -> Path:
    return reference.build(tmp_path_factory.mktemp("c-reference"))


@pytest.mark.parametrize("name", ["pam-linear-qsmc-ideal", "pam-full-qsmc", "ham-full-smc"])
def test_the_c_reference_reproduces_famsims_closed_loop(program, tmp_path, name):
    prepared = reference.prepare(reference.cases(duration=SHORT_RUN)[name])
    result = prepared.simulate()
    assert result.ok
    case_file = tmp_path / "case.txt"
    reference.write_case(case_file, prepared)
    c_run = reference.run(program, case_file, 1, tmp_path / "record.bin")
    assert c_run["status"] == 0
    assert c_run["record"].shape == result.record.shape == (2001, result.record.shape[1])
    agreement = reference.agreement(result.record, c_run["record"])
    # the runs move: a reference that held still would agree with nothing
    assert np.ptp(result.contraction) > 1e-4 and np.ptp(result.pressure) > 1e3
    assert agreement["relative"] <= 1e-9, agreement


def test_the_c_reference_follows_the_paths_the_benchmark_cases_leave_out(program, tmp_path):
    """Gravity, an environment spring, a scripted disturbance, Coulomb friction and PISMC."""
    from famsim.config import load_plant
    from famsim.params import FrictionModel, Mounting

    full = load_plant("pam-23mm-full")
    plant = full.replace(
        load=dataclasses.replace(
            full.load,
            mounting=Mounting.HANGING,
            environment_stiffness=200.0,
            environment_rest_contraction=0.002,
            disturbance_times=(0.5, 1.0, 1.5),
            disturbance_tensions=(0.0, 5.0, -3.0),
        ),
        friction=dataclasses.replace(
            full.friction, model=FrictionModel.COULOMB, coefficient=0.3, smoothing_velocity=0.01
        ),
    )
    case = dict(reference.cases(duration=SHORT_RUN)["pam-full-qsmc"])
    case.update(plant=plant, law="pismc", gains=dict(lam=40.0, q=2.0, eta=50.0, phi=0.05, kp=1e-6, ki=5.0))
    prepared = reference.prepare(case)
    result = prepared.simulate()
    assert result.ok
    assert np.ptp(result.tension) > 1.0  # the spring and the disturbance act
    reference.write_case(tmp_path / "case.txt", prepared)
    c_run = reference.run(program, tmp_path / "case.txt", 1, tmp_path / "record.bin")
    assert c_run["status"] == 0
    assert reference.agreement(result.record, c_run["record"])["relative"] <= 1e-9


def test_the_specialised_and_lean_builds_agree_and_refuse_other_models(tmp_path):
    cases = reference.cases(duration=0.2)
    linear = reference.prepare(cases["pam-linear-qsmc-ideal"])
    full = reference.prepare(cases["pam-full-qsmc"])
    special = reference.build(tmp_path, specialised_for=linear, name="-linear")
    generic = reference.build(tmp_path)
    reference.write_case(tmp_path / "linear.txt", linear)
    reference.write_case(tmp_path / "full.txt", full)
    one = reference.run(special, tmp_path / "linear.txt", 1, tmp_path / "a.bin")["record"]
    other = reference.run(generic, tmp_path / "linear.txt", 1, tmp_path / "b.bin")["record"]
    assert np.array_equal(one, other, equal_nan=True)
    # the lean build (reciprocals of constant divisors) rounds differently but computes the same
    lean = reference.build(tmp_path, specialised_for=full, name="-lean", reciprocals=True)
    full_record = full.simulate().record
    lean_record = reference.run(lean, tmp_path / "full.txt", 1, tmp_path / "c.bin")["record"]
    assert reference.agreement(full_record, lean_record)["relative"] <= 1e-9
    refused = subprocess.run([str(special), str(tmp_path / "full.txt"), "1"], capture_output=True, text=True)
    assert refused.returncode == 2 and "specialised" in refused.stderr


def test_the_c_reference_applies_a_delay_of_n_samples_as_famsim_does(program, tmp_path):
    """A controller latency of 4 samples: the C ring against famsim's compiled one; past the
    reference's 20 samples the case is refused."""
    case = dict(reference.cases(duration=SHORT_RUN)["ham-full-smc"])
    case.update(sensors=SensorSettings(position_resolution=1e-6, delay_samples=4))
    prepared = reference.prepare(case)
    result = prepared.simulate()
    assert result.ok
    np.testing.assert_array_equal(result.command[:4], 0.0)  # 0 V until the first command arrives
    assert np.ptp(result.command) > 0.1
    reference.write_case(tmp_path / "case.txt", prepared)
    c_run = reference.run(program, tmp_path / "case.txt", 1, tmp_path / "record.bin")
    assert c_run["status"] == 0
    assert reference.agreement(result.record, c_run["record"])["relative"] <= 1e-9
    text = (tmp_path / "case.txt").read_text(encoding="utf-8")
    sensors_line = next(line for line in text.splitlines() if line.startswith("sensors "))
    numbers = sensors_line.split()
    numbers[1 + 6] = "21"
    (tmp_path / "far.txt").write_text(text.replace(sensors_line, " ".join(numbers)), encoding="utf-8")
    done = subprocess.run([str(program), str(tmp_path / "far.txt"), "1"], capture_output=True, text=True)
    assert done.returncode == 2 and "computational delay" in done.stderr


def test_the_c_reference_refuses_a_parameter_it_does_not_model(program, tmp_path):
    """A field famsim adds to its plant must not be silently ignored by the reference."""
    prepared = reference.prepare(reference.cases(duration=0.2)["pam-linear-qsmc-ideal"])
    case_file = tmp_path / "case.txt"
    reference.write_case(case_file, prepared)
    with case_file.open("a", encoding="utf-8") as handle:
        handle.write("plant.tube.new_term 1.0\n")
    done = subprocess.run([str(program), str(case_file), "1"], capture_output=True, text=True)
    assert done.returncode == 2
    assert "plant.tube.new_term" in done.stderr


@pytest.mark.parametrize(
    ("case", "field", "value", "named"),
    [
        # the orifice valve's ISO 6358 ``b``: the reference has the ideal nozzle's law only
        ("pam-linear-qsmc-ideal", "plant.valve.critical_pressure_ratio", "0.3", "critical pressure ratio"),
        # the stand's guide friction: the reference has no friction on the load
        ("ham-full-smc", "plant.load.guide_friction", "4.0", "guide friction"),
    ],
)
def test_the_c_reference_reads_a_realistic_stands_effect_and_refuses_it_on(
    program, tmp_path, case, field, value, named
):
    """A realistic stand's effect the reference does not have is read at its default 0 and
    refused (exit 2, named) when set."""
    prepared = reference.prepare(reference.cases(duration=0.2)[case])
    case_file = tmp_path / "case.txt"
    reference.write_case(case_file, prepared)
    text = case_file.read_text(encoding="utf-8")
    assert f"{field} 0.0\n" in text
    case_file.write_text(text.replace(f"{field} 0.0\n", f"{field} {value}\n"), encoding="utf-8")
    done = subprocess.run([str(program), str(case_file), "1"], capture_output=True, text=True)
    assert done.returncode == 2
    assert named in done.stderr
