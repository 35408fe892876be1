"""famsim's Gymnasium environments: Gymnasium's own checker on every built-in preset and rig,
seeded determinism, the reward's definition, termination and truncation, rendering, and the
vector form against single environments."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import famsim.envs  # noqa: E402
from famsim.config import preset_names  # noqa: E402
from famsim.envs.slider import SliderEnv  # noqa: E402
from famsim.rigs.antagonist_file import rig_names  # noqa: E402
from famsim.rigs.joint_loop import JointSensors  # noqa: E402
from famsim.signal import SensorSettings  # noqa: E402
from famsim.trajectory import square_like  # noqa: E402

NOISY = SensorSettings(position_resolution=1e-6, pressure_noise=500.0, delay_samples=1)
SHORT = square_like(offset=0.0118, amplitude=0.0054, transition_time=0.2, cycles=1)


def _checked(env) -> None:  # noqa: ANN001
    with warnings.catch_warnings():
        # Gymnasium warns about unbounded Box entries (tension, rates): they are unbounded
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("preset", preset_names())
def test_check_env_passes_for_the_slider_on_every_preset(preset):
    _checked(gymnasium.make(famsim.envs.SLIDER_ID, preset=preset))


@pytest.mark.parametrize("rig", rig_names())
def test_check_env_passes_for_the_joint_on_every_rig(rig):
    _checked(gymnasium.make(famsim.envs.JOINT_ID, rig=rig))


def _rollout(env_id: str, seed: int, steps: int, **kwargs):
    env = gymnasium.make(env_id, **kwargs)
    env.action_space.seed(seed)
    observation, _ = env.reset(seed=seed)
    observations, rewards = [observation], []
    for _ in range(steps):
        observation, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        observations.append(observation)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards)


@pytest.mark.parametrize(
    "env_id, kwargs",
    [
        (famsim.envs.SLIDER_ID, {"sensors": NOISY, "trajectory": SHORT}),
        (famsim.envs.JOINT_ID, {"sensors": JointSensors(angle_noise=1e-4, pressure_noise=500.0)}),
    ],
)
def test_a_seeded_random_policy_rollout_is_identical_twice(env_id, kwargs):
    first = _rollout(env_id, 7, 300, **kwargs)
    second = _rollout(env_id, 7, 300, **kwargs)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    other = _rollout(env_id, 8, 300, **kwargs)
    assert not np.array_equal(first[0], other[0])  # the seed matters (noise and actions)


def test_the_reward_is_tracking_error_and_command_activity():
    env = SliderEnv("pam-23mm-full", SHORT, error_scale=1e-3, command_penalty=0.5)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([0.3]))
    assert reward == pytest.approx(-((info["error"] / 1e-3) ** 2) - 0.5 * 0.3**2, rel=1e-12)
    _, reward, _, _, info = env.step(np.array([-0.2]))
    assert reward == pytest.approx(-((info["error"] / 1e-3) ** 2) - 0.5 * 0.5**2, rel=1e-12)
    assert info["command"] == pytest.approx(-2.0)


def test_truncation_at_the_trajectorys_end():
    env = SliderEnv("pam-23mm-full", SHORT)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.array([0.0]))
        assert not terminated
        steps += 1
    assert steps == round(SHORT.duration / 1e-3)
    assert info["time"] == pytest.approx(SHORT.duration)


def test_termination_when_the_rig_leaves_its_range():
    """The HAM A15's stiff hydraulic chamber integrated with RK4 steps of 1 ms, far too long
    for its bulk modulus, leaves the physical range within a few samples (the stand's check,
    not the environment's): the episode ends there, terminated."""
    env = SliderEnv("ham-a15-linear", sample_period=1e-3, dt=1e-3)
    env.reset(seed=0)
    for _ in range(200):
        _, reward, terminated, truncated, info = env.step(np.array([1.0]))
        if terminated:
            break
    assert terminated and not truncated
    assert info["status"] != 0 and reward == famsim.envs.base.FAILURE_REWARD


def test_render_draws_the_run_so_far():
    env = gymnasium.make(famsim.envs.SLIDER_ID, trajectory=SHORT, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.array([0.2], dtype=np.float32))
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 10  # lines drawn, not a blank canvas
    quiet = gymnasium.make(famsim.envs.SLIDER_ID, trajectory=SHORT)
    quiet.reset(seed=0)
    assert quiet.render() is None


def test_the_vector_form_is_one_environment_per_seed():
    seeds = [3, 4, 5]
    vector, observations, _ = famsim.envs.make_vector(
        famsim.envs.SLIDER_ID, seeds, sensors=NOISY, trajectory=SHORT
    )
    actions = np.array([[0.1], [-0.1], [0.3]], dtype=np.float32)
    stepped = vector.step(actions)[0]
    for index, seed in enumerate(seeds):
        single = gymnasium.make(famsim.envs.SLIDER_ID, sensors=NOISY, trajectory=SHORT)
        first, _ = single.reset(seed=seed)
        np.testing.assert_array_equal(observations[index], first)
        np.testing.assert_array_equal(stepped[index], single.step(actions[index])[0])
    vector.close()


def test_check_env_passes_with_rendering():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(gymnasium.make(famsim.envs.SLIDER_ID, trajectory=SHORT, render_mode="rgb_array").unwrapped)


def test_a_clear_message_without_gymnasium(monkeypatch):
    import importlib.util
    import sys

    monkeypatch.setitem(sys.modules, "gymnasium", None)
    spec = importlib.util.spec_from_file_location("famsim_envs_copy", famsim.envs.__file__)
    module = importlib.util.module_from_spec(spec)
    with pytest.raises(ImportError, match=r"pip install 'famsim\[interop\]'"):
        spec.loader.exec_module(module)
