"""Trajectories: boundary conditions and analytic derivatives against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from famsim import trajectory as tr


def _finite_difference_check(trajectory: tr.Trajectory, times: np.ndarray, h: float = 1e-5) -> None:
    """Each derivative equals the central difference of the one below it."""
    here = trajectory.evaluate(times)
    ahead = trajectory.evaluate(times + h)
    behind = trajectory.evaluate(times - h)
    pairs = [("position", "velocity"), ("velocity", "acceleration"), ("acceleration", "jerk")]
    for lower, higher in pairs:
        numeric = (getattr(ahead, lower) - getattr(behind, lower)) / (2 * h)
        analytic = getattr(here, higher)
        scale = max(np.max(np.abs(analytic)), 1e-12)
        assert np.max(np.abs(numeric - analytic)) <= 1e-5 * scale, (lower, higher)


def test_transition_starts_and_ends_at_rest_with_zero_jerk():
    move = tr.transition(2e-3, 9e-3, 5.0)
    ends = move.evaluate([0.0, 5.0])
    np.testing.assert_allclose(ends.position, [2e-3, 9e-3], rtol=0, atol=1e-15)
    for name in ("velocity", "acceleration", "jerk"):
        np.testing.assert_allclose(getattr(ends, name), 0.0, atol=1e-15)


def test_transition_is_symmetric_about_its_midpoint():
    move = tr.transition(0.0, 1.0, 2.0)
    mid = move.evaluate(1.0)
    assert mid.position[0] == pytest.approx(0.5, abs=1e-14)
    early, late = move.evaluate([0.3, 1.7]).position
    assert early + late == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize(
    "trajectory",
    [
        tr.transition(1e-3, 7e-3, 0.8),
        tr.sine(15.88e-3, 12.7e-3, 1.0, 3.0),
        tr.square_like(11.8e-3, 5.4e-3, 5.0, 1, rest_time=10.0),
    ],
)
def test_derivatives_match_finite_differences(trajectory):
    times = np.linspace(0.05, trajectory.duration - 0.05, 97)
    _finite_difference_check(trajectory, times)


def test_square_like_visits_its_set_points_and_rests():
    wave = tr.square_like(11.8e-3, 5.4e-3, 5.0, 2, rest_time=10.0)
    assert wave.duration == pytest.approx(2 * 2 * (5.0 + 10.0) + 10.0)
    at = wave.evaluate([0.0, 5.0, 15.0, 20.0, 30.0, 35.0])
    np.testing.assert_allclose(at.position, [6.4e-3, 6.4e-3, 17.2e-3, 17.2e-3, 6.4e-3, 6.4e-3], atol=1e-15)
    assert np.all(at.velocity == 0.0)


def test_square_like_without_rest_is_continuous_transitions():
    wave = tr.square_like(0.0, 1.0, 2.0, 3)
    assert wave.duration == pytest.approx(12.0)
    times = np.linspace(0.0, 12.0, 1201)
    positions = wave.evaluate(times).position
    assert positions.min() == pytest.approx(-1.0) and positions.max() == pytest.approx(1.0)
    assert np.max(np.abs(np.diff(positions))) < 0.05  # no jumps


def test_sine_starts_at_rest_at_its_lowest_point():
    wave = tr.sine(16e-3, 5e-3, 0.25, 8.0)
    start = wave.evaluate(0.0)
    assert start.position[0] == pytest.approx(11e-3)
    assert start.velocity[0] == pytest.approx(0.0, abs=1e-15)
    assert wave.evaluate(2.0).position[0] == pytest.approx(21e-3)


def test_step_and_set_points():
    jump = tr.step(0.0, 12.7e-3, 1.0, 3.0)
    np.testing.assert_allclose(jump.evaluate([0.5, 0.999, 1.0, 2.9]).position, [0, 0, 12.7e-3, 12.7e-3])
    points = tr.setpoints([1e-3, 4e-3, 2e-3], [1.0, 2.0, 1.0], transition_time=0.5)
    assert points.duration == pytest.approx(5.0)
    np.testing.assert_allclose(points.evaluate([0.5, 2.5, 4.9]).position, [1e-3, 4e-3, 2e-3])


def test_after_its_end_a_trajectory_holds_its_last_position():
    wave = tr.sine(0.0, 1.0, 1.0, 1.25)
    after = wave.evaluate([1.25, 5.0])
    np.testing.assert_allclose(after.position, [0.0, 0.0], atol=1e-12)
    assert after.velocity[1] == 0.0


def test_then_appends_in_time():
    both = tr.hold(1.0, 2.0).then(tr.transition(1.0, 3.0, 1.0))
    assert both.duration == pytest.approx(3.0)
    assert both.evaluate(3.0).position[0] == pytest.approx(3.0)


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: tr.transition(0.0, 1.0, 0.0), "positive"),
        (lambda: tr.square_like(0.0, 1.0, 1.0, 0), "at least one cycle"),
        (lambda: tr.step(0.0, 1.0, 5.0, 3.0), "inside the run"),
        (lambda: tr.sine(0.0, 1.0, -1.0, 1.0), "frequency"),
        (lambda: tr.setpoints([1.0], [1.0, 2.0]), "as many hold times"),
    ],
)
def test_bad_trajectories_are_refused(build, message):
    with pytest.raises(ValueError, match=message):
        build()
