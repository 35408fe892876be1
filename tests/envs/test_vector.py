"""The compiled vector environment (famsim.envs.vector) against Gymnasium's synchronous
vector of single famsim/Slider-v0 environments: the same seeds and actions must give the
same bits, through auto-resets, noisy and shaped command paths, and a rig that fails."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import famsim.envs  # noqa: E402
from famsim.envs.vector import JointVectorEnv, SliderVectorEnv  # noqa: E402
from famsim.rigs.joint_loop import JointSensors  # noqa: E402
from famsim.signal import SensorSettings  # noqa: E402
from famsim.trajectory import square_like  # noqa: E402

SHORT = square_like(offset=0.0118, amplitude=0.0054, transition_time=0.1, cycles=1)
SHAPED = SensorSettings(
    position_resolution=1e-6,
    pressure_noise=500.0,
    force_noise=0.2,
    delay_samples=1,
    dac_resolution=20.0 / 2**12,
    valve_dead_band=0.3,
    valve_hysteresis=0.2,
    timing_jitter=3e-4,
)


def _both(count: int, env_id: str = famsim.envs.SLIDER_ID, **kwargs):  # noqa: ANN202
    compiled = gymnasium.make_vec(env_id, num_envs=count, vectorization_mode="vector_entry_point", **kwargs)
    synchronous = gymnasium.make_vec(env_id, num_envs=count, vectorization_mode="sync", **kwargs)
    return compiled, synchronous


def _assert_same_rollout(compiled, synchronous, seeds, steps: int, action_seed: int) -> dict[str, int]:
    first = compiled.reset(seed=seeds)
    second = synchronous.reset(seed=seeds)
    np.testing.assert_array_equal(first[0], second[0])
    width = compiled.single_action_space.shape[0]
    actions = (
        np.random.default_rng(action_seed).uniform(-1.0, 1.0, (steps, len(seeds), width)).astype(np.float32)
    )
    seen = {"truncations": 0, "terminations": 0}
    for k in range(steps):
        a = compiled.step(actions[k])
        b = synchronous.step(actions[k])
        for name, left, right in zip(("observation", "reward", "terminated", "truncated"), a[:4], b[:4]):
            np.testing.assert_array_equal(left, right, err_msg=f"{name} at step {k}")
        for key in ("error", "command", "status", "time"):
            if key in b[4]:
                np.testing.assert_array_equal(a[4][key], b[4][key], err_msg=f"info {key} at step {k}")
        np.testing.assert_array_equal(a[4]["state"], np.stack(b[4]["state"]), err_msg=f"state at step {k}")
        seen["truncations"] += int(np.sum(a[3]))
        seen["terminations"] += int(np.sum(a[2]))
    return seen


def test_bit_identical_to_the_synchronous_vector_through_auto_resets():
    compiled, synchronous = _both(3, preset="pam-23mm-full", trajectory=SHORT, sensors=SHAPED)
    seen = _assert_same_rollout(compiled, synchronous, [11, 12, 13], 450, action_seed=5)
    assert seen["truncations"] == 6  # each of the 3 ended its 200-sample task twice: resets were exercised
    second = _assert_same_rollout(compiled, synchronous, [11, 12, 13], 30, action_seed=6)
    assert second["truncations"] == 0
    compiled.close()
    synchronous.close()


def test_bit_identical_with_ideal_sensors_on_the_linear_ham():
    compiled, synchronous = _both(2, preset="ham-a12-linear", trajectory=SHORT)
    _assert_same_rollout(compiled, synchronous, [1, 2], 120, action_seed=9)


def test_a_failing_rig_terminates_as_the_single_environment_does():
    """The HAM A15 integrated with 1 ms RK4 steps leaves its range within a few samples
    (tests/envs/test_envs.py); the episode ends with the failure reward, then auto-resets."""
    compiled, synchronous = _both(2, preset="ham-a15-linear", sample_period=1e-3, dt=1e-3)
    seen = _assert_same_rollout(compiled, synchronous, [0, 1], 60, action_seed=3)
    assert seen["terminations"] >= 2


JOINT_SHORT = square_like(offset=0.0, amplitude=0.2, transition_time=0.1, cycles=1)


def test_the_joint_is_bit_identical_to_the_synchronous_vector_through_auto_resets():
    sensors = JointSensors(angle_resolution=1e-4, angle_noise=1e-4, pressure_noise=500.0, delay_samples=1)
    compiled, synchronous = _both(2, famsim.envs.JOINT_ID, trajectory=JOINT_SHORT, sensors=sensors)
    seen = _assert_same_rollout(compiled, synchronous, [21, 22], 420, action_seed=4)
    assert seen["truncations"] == 4


def test_the_joint_with_ideal_sensors_on_the_ham_rig():
    compiled, synchronous = _both(2, famsim.envs.JOINT_ID, rig="joint-ham-a12", trajectory=JOINT_SHORT)
    _assert_same_rollout(compiled, synchronous, [5, 6], 100, action_seed=8)


@pytest.mark.parametrize(
    "env_id, kind, size",
    [(famsim.envs.SLIDER_ID, SliderVectorEnv, 6), (famsim.envs.JOINT_ID, JointVectorEnv, 7)],
)
def test_make_vector_uses_the_compiled_form(env_id, kind, size):
    vector, observations, _ = famsim.envs.make_vector(env_id, [4, 5])
    assert isinstance(vector.unwrapped, kind)
    assert observations.shape == (2, size) and observations.dtype == np.float32
    assert vector.observation_space.contains(observations)


def test_unusable_arguments_are_refused_with_a_message():
    with pytest.raises(ValueError, match="num_envs"):
        SliderVectorEnv(0, trajectory=SHORT)
    with pytest.raises(ValueError, match="does not render"):
        SliderVectorEnv(2, trajectory=SHORT, render_mode="rgb_array")
    vector = SliderVectorEnv(2, trajectory=SHORT)
    with pytest.raises(RuntimeError, match="reset"):
        vector.step(np.zeros((2, 1), dtype=np.float32))
    with pytest.raises(ValueError, match="2 seeds"):
        vector.reset(seed=[1, 2, 3])
    vector.reset(seed=0)
    with pytest.raises(ValueError, match="environment 1 must be finite"):
        vector.step(np.array([[0.0], [np.nan]], dtype=np.float32))


def test_n_samples_of_delay_are_bit_identical_to_the_synchronous_vector():
    """A controller latency of several samples (``delay_samples = 4``): the compiled vector's
    ring per environment against each single environment's, through an auto-reset."""
    sensors = SensorSettings(position_resolution=1e-6, pressure_noise=500.0, delay_samples=4)
    compiled, synchronous = _both(2, preset="pam-23mm-full", trajectory=SHORT, sensors=sensors)
    seen = _assert_same_rollout(compiled, synchronous, [3, 4], 230, action_seed=2)
    assert seen["truncations"] == 2
    joint = JointSensors(angle_resolution=1e-4, pressure_noise=500.0, delay_samples=3)
    compiled, synchronous = _both(2, famsim.envs.JOINT_ID, trajectory=JOINT_SHORT, sensors=joint)
    _assert_same_rollout(compiled, synchronous, [7, 8], 120, action_seed=1)
