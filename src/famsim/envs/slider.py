"""``famsim/Slider-v0``: track a contraction reference with one muscle on the slider.

The environment is famsim's :class:`famsim.stand.SimulatedStand` (the rig, its valve lag,
sensors with their noise and the command's delay), sampled at the controller's period; an
action is one sample's command, held over the sample (zero-order hold) and integrated with
fixed RK steps, exactly as famsim's closed-loop runner does.

Spaces (float32)
----------------
action : ``Box(-1, 1, (1,))``: the valve command as a share of the valve's limit
    (``u = action * max_command`` [V]; 10 V for the built-in presets)
observation : ``Box((6,))``, SI:
    0. measured contraction [m] (the encoder's reading)
    1. measured gauge pressure [Pa]
    2. measured load-cell tension [N]
    3. desired contraction ``x_D`` [m] at this sample
    4. desired velocity ``xd_D`` [m/s]
    5. the previous command [V]

Reward: :mod:`famsim.envs.base` (``error_scale`` 1 mm by default). Termination: the rig
leaves its physical range (vacuum, the braid's limit, a non-finite state: the stand's
status, in ``info["status"]``). Truncation: the trajectory's end. ``reset(seed=s)`` seeds the
sensor noise; the same seed gives the same episode. ``info`` carries the true state
(``"state"``: contraction, velocity, pressure, valve), ``"time"`` [s] and ``"error"`` [m].
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from famsim.envs.base import FAILURE_REWARD, History, draw, reward
from famsim.params import PlantParameters
from famsim.signal import SensorSettings
from famsim.stand import SimulatedStand, StandStopped
from famsim.trajectory import Trajectory, reference_at, square_like


def default_trajectory(plant: PlantParameters) -> Trajectory:
    """The task when none is given: one square-like cycle between 30% and 70% of the stroke
    the stand holds at rest, 1 s transitions (a 2 s episode)."""
    from famsim.preflight import holdable_stroke

    stroke = holdable_stroke(plant)
    return square_like(offset=0.5 * stroke, amplitude=0.2 * stroke, transition_time=1.0, cycles=1)


class SliderEnv(gymnasium.Env):
    """One muscle on the slider as a Gymnasium environment (module docstring).

    Parameters
    ----------
    preset : a built-in preset name or a preset TOML path, or a PlantParameters
    trajectory : the contraction reference (:mod:`famsim.trajectory`); default
        :func:`default_trajectory`
    sample_period : [s] the controller's (one step)
    dt : [s] the RK4 integrator step; ``sample_period`` a whole multiple of it
    sensors : the stand's sensors (default ideal: no noise, no resolution, no delay)
    valve_bandwidth : [Hz] the valve's first-order lag; default the preset's own
    error_scale : [m] the error that costs a reward of 1 a sample
    command_penalty : weight of the command-activity term (:mod:`famsim.envs.base`)
    render_mode : ``None`` or ``"rgb_array"`` (the run so far, drawn)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        preset: str | PlantParameters = "pam-23mm-full",
        trajectory: Trajectory | None = None,
        *,
        sample_period: float = 1e-3,
        dt: float = 1e-4,
        sensors: SensorSettings | None = None,
        valve_bandwidth: float | None = None,
        error_scale: float = 1e-3,
        command_penalty: float = 0.01,
        render_mode: str | None = None,
    ) -> None:
        from famsim.closed_loop import with_valve_bandwidth
        from famsim.config import load_plant

        plant = preset if isinstance(preset, PlantParameters) else load_plant(str(preset))
        self.plant = with_valve_bandwidth(plant, valve_bandwidth)
        self.trajectory = default_trajectory(self.plant) if trajectory is None else trajectory
        if not (math.isfinite(error_scale) and error_scale > 0.0):
            raise ValueError(f"error_scale must be positive (got {error_scale!r} m)")
        if not (math.isfinite(command_penalty) and command_penalty >= 0.0):
            raise ValueError(f"command_penalty must be zero or positive (got {command_penalty!r})")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; use None or 'rgb_array'")
        self.error_scale = float(error_scale)
        self.command_penalty = float(command_penalty)
        self.render_mode = render_mode
        self.stand = SimulatedStand(
            self.plant,
            sensors if sensors is not None else SensorSettings(),
            sample_period=sample_period,
            dt=dt,
            duration=self.trajectory.duration,
            initial_position=self.trajectory.initial_position,
        )
        self.max_command = float(self.plant.valve.max_command)
        supply = float(self.plant.fluid.supply_pressure)
        length = float(self.plant.geometry.relaxed_length)
        atmosphere = float(self.plant.fluid.atmospheric_pressure)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        # bounds wide enough for any reading a run inside the rig's range gives (noise included)
        low = np.array([-length, -atmosphere, -np.inf, -length, -np.inf, -self.max_command], dtype=np.float32)
        high = np.array([length, 4.0 * supply, np.inf, length, np.inf, self.max_command], dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._low, self._high = low, high
        self.history = History(1)
        self.previous_command = 0.0

    # -- Gymnasium API -------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):  # noqa: ANN201
        super().reset(seed=seed)
        noise_seed = int(self.np_random.integers(0, 2**31 - 1))
        measurement = self.stand.reset(noise_seed)
        self.previous_command = 0.0
        self.history.clear()
        self._record()
        return self._observation(measurement), self._info(0.0)

    def step(self, action):  # noqa: ANN001, ANN201
        if self.stand.sample < 0:
            raise RuntimeError("reset the environment before stepping it")
        share = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], -1.0, 1.0))
        command = share * self.max_command
        change = command - self.previous_command
        try:
            measurement = self.stand.step(command)
        except StandStopped:
            self.previous_command = command
            status = int(self._status())
            info = self._info(command)
            info["status"] = status
            observation = self._observation_from_state(command)
            return observation, FAILURE_REWARD, True, False, info
        self.previous_command = command
        self._record()
        error = self._error()
        step_reward = reward(error, self.error_scale, (change,), (self.max_command,), self.command_penalty)
        truncated = self.stand.sample >= self.stand.samples
        return self._observation(measurement), step_reward, False, truncated, self._info(command, error)

    def render(self):  # noqa: ANN201
        if self.render_mode != "rgb_array":
            return None
        return draw(self.history, position_label="contraction [mm]", scale=1e3, command_labels=("command",))

    def close(self) -> None:
        self.stand.close()

    # -- helpers ------------------------------------------------------------------------------

    def _time(self) -> float:
        return self.stand.sample * self.stand.sample_period

    def _reference(self) -> tuple[float, float]:
        desired = reference_at(self.trajectory.segments, self._time())
        return float(desired[0]), float(desired[1])

    def _error(self) -> float:
        return float(self.stand.state[0]) - self._reference()[0]

    def _observation(self, measurement) -> np.ndarray:  # noqa: ANN001 - famsim.stand.Measurement
        desired, desired_velocity = self._reference()
        values = (
            measurement.position,
            measurement.pressure,
            measurement.tension,
            desired,
            desired_velocity,
            self.previous_command,
        )
        observation = np.array(values, dtype=np.float32)
        np.clip(observation, self._low, self._high, out=observation)
        return observation

    def _observation_from_state(self, command: float) -> np.ndarray:
        """After a failure the stand gives no reading: the last true state, clipped into the space."""
        z = np.nan_to_num(self.stand.state, nan=0.0, posinf=0.0, neginf=0.0)
        desired, desired_velocity = self._reference()
        values = (z[0], z[2], 0.0, desired, desired_velocity, command)
        return np.clip(
            np.array(values, dtype=np.float32), self.observation_space.low, self.observation_space.high
        )

    def _status(self) -> int:
        from famsim.rigs import slider

        return slider.check_state(self.stand.state, self.stand.healthy)

    def _record(self) -> None:
        if self.render_mode == "rgb_array":
            self.history.add(
                self._time(), self.stand.state[0], self._reference()[0], np.array([self.stand.applied])
            )

    def _info(self, command: float, error: float | None = None) -> dict[str, Any]:
        return {
            "time": self._time(),
            "state": self.stand.state.copy(),
            "error": self._error() if error is None else error,
            "command": float(command),
            "status": 0,
        }
