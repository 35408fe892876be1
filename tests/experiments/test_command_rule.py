"""The tuning's command rule on closed-loop runs: it rejects the two commands that motivated
issue 13 and accepts a well-tuned law's dither about zero with a noisy sensor."""

import tomllib

import numpy as np

from famsim.experiments.run import command_limit, simulate
from famsim.experiments.spec import builtin_path, load_experiment, parse_experiment
from famsim.experiments.tuning import LIMITS
from famsim.metrics import command_activity, rms_error, sign_changes


def _activity(spec, law, trajectory, gains):
    result = simulate(spec, law, trajectory, gains)
    assert result.ok
    activity = command_activity(
        result.time, result.command, limit=command_limit(spec, gains), valve_bandwidth=spec.valve_bandwidth
    )
    return result, activity


def _case_study_1(**changes) -> tuple:
    """Case study 1's stand with one law and one trajectory."""
    document = tomllib.loads(builtin_path("pam-case-study-1").read_text())
    document["stand"].update(changes.pop("stand", {}))
    document["trajectories"] = [changes.pop("trajectory")]
    document["experiment"]["tune_on"] = document["trajectories"][0]["name"]
    name = changes.pop("law")
    document["laws"] = [law for law in document["laws"] if law["name"] == name]
    document["reported"], document["claims"] = [], []
    spec = parse_experiment(document, "case.toml")
    return spec, spec.laws[0], spec.trajectories[0]


def test_a_chattering_qsmc_on_a_slow_sine_is_rejected_though_it_never_saturates():
    """The PAM 23 mm qSMC on a 0.3 Hz sine (issue 13: +-0.05 mm chatter, 92 sign changes a
    second under the RMS-only tuner on the old core). On today's stand, twice the tuned kp
    gives that kind of command: never at the limit, swinging across the valve's dead band some
    30 times a second with a chatter of about 0.1 mm; the rule rejects it for its reversals
    alone, while the tuned kp (the tuning start) is accepted."""
    spec, law, sine = _case_study_1(
        law="qsmc",
        trajectory={
            "name": "sine-0.3",
            "kind": "sine",
            "offset": "11.8 mm",
            "amplitude": "5.4 mm",
            "frequency": "0.3 Hz",
            "duration": "6 s",
        },
    )
    chattering = law.tuning_start.replace(lam=20.0, eta=113.0, phi=0.07, kp=2.5e-4)
    result, activity = _activity(spec, law, sine, chattering)
    assert activity.saturated_fraction < LIMITS.max_saturated_fraction
    assert activity.sign_changes_per_s > 2.5 * LIMITS.max_sign_changes_per_s
    late = result.error[result.time > 3.0]
    assert 0.03e-3 < np.std(late) < 0.3e-3  # a chatter of a tenth of a millimetre
    excess, reason = LIMITS.violations(activity.to_dict())
    assert excess > 0.0 and reason.startswith("valve reversals")
    tuned, tuned_activity = _activity(spec, law, sine, law.tuning_start)
    assert LIMITS.violations(tuned_activity.to_dict()) == (0.0, "")
    assert rms_error(tuned.error, time=tuned.time) < rms_error(result.error, time=result.time)


def test_a_limit_cycle_of_the_linear_model_smc_on_the_39_mm_pam_is_rejected():
    """The PAM 39 mm SMC with the linear model (issue 13: a 43 Hz limit cycle, +-5 V on every
    rise). lam = 120 1/s gives it on today's stand: a cycle at 40-48 Hz whose command swings
    +-5 V and more, saturating less than 5 % of the time (the saturation limit alone would pass
    it): the valve follows it across its dead band at twice the cycle's frequency."""
    spec, law, square = _case_study_1(
        law="smc",
        stand={"plant": "pam-39mm-full", "model": "pam-39mm-linear"},
        trajectory={
            "name": "square",
            "kind": "square-like",
            "offset": "15 mm",
            "amplitude": "8 mm",
            "transition_time": "2 s",
            "cycles": 1,
        },
    )
    result, activity = _activity(
        spec, law, square, law.tuning_start.replace(lam=120.0, eta=20.0, phi=0.05, kp=1.0)
    )
    wobble = result.command - np.convolve(result.command, np.ones(101) / 101, mode="same")  # the cycle alone
    spectrum = np.abs(np.fft.rfft(wobble))
    frequency = np.fft.rfftfreq(wobble.size, spec.sample_period)
    assert 40.0 <= frequency[np.argmax(spectrum[5:]) + 5] <= 48.0
    assert np.percentile(np.abs(wobble), 99) > 5.0  # [V]
    assert activity.saturated_fraction < LIMITS.max_saturated_fraction
    assert activity.sign_changes_per_s > 3 * LIMITS.max_sign_changes_per_s
    excess, reason = LIMITS.violations(activity.to_dict())
    assert excess > 0.0 and "valve reversals" in reason


def test_a_well_tuned_pismc_dithering_at_rest_with_the_string_pot_noise_is_accepted():
    """PISMC with case study 2's 10 um string potentiometer, resting for 10 s: its command
    dithers about zero (the first pass's +-1 % band counted this as chatter and rejected the
    set), but inside the valve's dead band, so the valve does not reverse: accepted."""
    spec = load_experiment("pam-case-study-2")
    law = spec.laws[0]
    rest = spec.trajectory("square-rest")
    result, activity = _activity(spec, law, rest, law.tuning_start)
    duration = result.time[-1] - result.time[0]
    limit = command_limit(spec, law.tuning_start)
    assert (
        sign_changes(result.command, 0.01 * limit) / duration > LIMITS.max_sign_changes_per_s
    )  # the old count
    assert activity.sign_changes_per_s < 1.0
    assert LIMITS.violations(activity.to_dict()) == (0.0, "")
    assert np.max(np.abs(result.error)) < 0.38e-3  # within the seed's 0.38 mm
