"""``famsim/Joint-v0``: track an angle reference with the antagonistic joint (docs/joint.md).

The environment steps the rig's own compiled ``advance`` (:mod:`famsim.rigs.antagonist`: the
two muscles, their valves' lags, the joint's hard stops), holding each action's two commands
over one sample (zero-order hold, fixed RK4 steps), and reads the joint stand's sensors
(:class:`famsim.rigs.joint_loop.JointSensors`: an encoder and two pressure transducers, with
their resolution, noise and the command's delay) as famsim's joint loop does.

Spaces (float32)
----------------
action : ``Box(-1, 1, (2,))``: the flexor's and the extensor's valve commands as shares of
    their limits (``u_i = action_i * max_command_i`` [V])
observation : ``Box((7,))``, SI:
    0. measured angle [rad]
    1. measured flexor gauge pressure [Pa]
    2. measured extensor gauge pressure [Pa]
    3. desired angle [rad] at this sample
    4. desired angular rate [rad/s]
    5. the previous flexor command [V]
    6. the previous extensor command [V]

Reward: :mod:`famsim.envs.base` (``error_scale`` 0.01 rad by default). Termination: a muscle
leaves its physical range (the rig's ``check_state`` status, in ``info["status"]``).
Truncation: the trajectory's end. The joint starts at rest at the reference's first angle
with its chambers sharing ``co_contraction`` [Pa]. ``reset(seed=s)`` seeds the sensor noise.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from famsim.envs.base import FAILURE_REWARD, History, draw, reward
from famsim.integrate import method as integration_method
from famsim.rigs import antagonist
from famsim.rigs.antagonist import JointRig
from famsim.rigs.joint_loop import JointSensors
from famsim.signal import DelayLine, measure, sensor_noise
from famsim.simulate import steps_per_sample
from famsim.trajectory import Trajectory, reference_at, square_like


def default_trajectory(rig: JointRig) -> Trajectory:
    """The task when none is given: one square-like cycle of +-25% of the narrower joint
    limit about 0 rad, 1 s transitions (a 2 s episode)."""
    reach = 0.25 * min(abs(rig.angle_min), abs(rig.angle_max))
    return square_like(offset=0.0, amplitude=reach, transition_time=1.0, cycles=1)


class JointEnv(gymnasium.Env):
    """The antagonistic joint as a Gymnasium environment (module docstring).

    Parameters
    ----------
    rig : a built-in rig name (``joint-pam-23mm``, ``joint-ham-a12``) or rig TOML path, or a
        :class:`famsim.rigs.antagonist.JointRig`
    trajectory : the angle reference [rad]; default :func:`default_trajectory`
    co_contraction : [Pa] ``P_f + P_e`` at rest at the start; default 65% of the smaller
        supply pressure
    sample_period, dt : [s] the controller's period (one step) and the RK4 step
    sensors : :class:`famsim.rigs.joint_loop.JointSensors` (default ideal)
    error_scale : [rad]; command_penalty : see :mod:`famsim.envs.base`
    render_mode : ``None`` or ``"rgb_array"``
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        rig: str | JointRig = "joint-pam-23mm",
        trajectory: Trajectory | None = None,
        *,
        co_contraction: float | None = None,
        sample_period: float = 1e-3,
        dt: float = 1e-4,
        sensors: JointSensors | None = None,
        error_scale: float = 0.01,
        command_penalty: float = 0.01,
        render_mode: str | None = None,
    ) -> None:
        from famsim.rigs.antagonist_file import load_rig

        self.rig = rig if isinstance(rig, JointRig) else load_rig(str(rig))
        self.parameters = self.rig.parameters()
        self.trajectory = default_trajectory(self.rig) if trajectory is None else trajectory
        supplies = (self.rig.flexor.fluid.supply_pressure, self.rig.extensor.fluid.supply_pressure)
        self.co_contraction = 0.65 * min(supplies) if co_contraction is None else float(co_contraction)
        if not (math.isfinite(error_scale) and error_scale > 0.0):
            raise ValueError(f"error_scale must be positive (got {error_scale!r} rad)")
        if not (math.isfinite(command_penalty) and command_penalty >= 0.0):
            raise ValueError(f"command_penalty must be zero or positive (got {command_penalty!r})")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; use None or 'rgb_array'")
        self.error_scale, self.command_penalty, self.render_mode = (
            float(error_scale),
            float(command_penalty),
            render_mode,
        )
        self.sensors = sensors if sensors is not None else JointSensors()
        self.sample_period, self.dt = float(sample_period), float(dt)
        self.steps = steps_per_sample(self.sample_period, self.dt, "controller sample period")
        self.samples = steps_per_sample(self.trajectory.duration, self.sample_period, "trajectory duration")
        self.tableau = integration_method("rk4").padded()
        self.work = antagonist.work_array()
        # the start: at rest at the reference's first angle (refused here, clearly, if it cannot be)
        self.rest = antagonist.resting_state(
            self.parameters, self.trajectory.initial_position, self.co_contraction
        )
        self.limits = np.array([self.rig.flexor.valve.max_command, self.rig.extensor.valve.max_command])
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        top = 4.0 * max(supplies)
        atmosphere = max(
            self.rig.flexor.fluid.atmospheric_pressure, self.rig.extensor.fluid.atmospheric_pressure
        )
        low = np.array(
            [-math.pi, -atmosphere, -atmosphere, -math.pi, -np.inf, -self.limits[0], -self.limits[1]],
            dtype=np.float32,
        )
        high = np.array(
            [math.pi, top, top, math.pi, np.inf, self.limits[0], self.limits[1]], dtype=np.float32
        )
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.history = History(2)
        self.state = self.rest.copy()
        self.sample = -1

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):  # noqa: ANN201
        super().reset(seed=seed)
        noisy = self.sensors.angle_noise > 0.0 or self.sensors.pressure_noise > 0.0
        noise_seed = int(self.np_random.integers(0, 2**31 - 1))
        self.noise = sensor_noise(self.samples + 1, noise_seed) if noisy else np.zeros((self.samples + 1, 3))
        self.state = self.rest.copy()
        antagonist.enforce_limits(self.state, self.parameters)
        self.sample = 0
        self.previous = np.zeros(2)
        self.delay = DelayLine(int(self.sensors.delay_samples), 2)  # the commands' latency, 0 V at the start
        self.applied = np.zeros(2)
        self.history.clear()
        self._record()
        return self._observation(), self._info()

    def step(self, action):  # noqa: ANN001, ANN201
        if self.sample < 0:
            raise RuntimeError("reset the environment before stepping it")
        shares = np.clip(np.asarray(action, dtype=float).reshape(-1)[:2], -1.0, 1.0)
        commands = shares * self.limits
        change = commands - self.previous
        applied = self.delay.push(commands)
        self.applied = np.array(applied, dtype=float)
        a, b, c, stages = self.tableau
        status, _ = antagonist.advance(
            self.sample * self.sample_period,
            float(self.applied[0]),
            float(self.applied[1]),
            self.parameters,
            self.dt,
            a,
            b,
            c,
            stages,
            self.steps,
            self.state,
            self.work,
        )
        self.sample += 1
        self.previous = commands
        if status != 0:
            info = self._info()
            info["status"] = int(status)
            observation = np.clip(
                np.nan_to_num(self._observation(), nan=0.0),
                self.observation_space.low,
                self.observation_space.high,
            )
            return observation, FAILURE_REWARD, True, False, info
        self._record()
        step_reward = reward(self._error(), self.error_scale, change, self.limits, self.command_penalty)
        return self._observation(), step_reward, False, self.sample >= self.samples, self._info()

    def render(self):  # noqa: ANN201
        if self.render_mode != "rgb_array":
            return None
        return draw(
            self.history,
            position_label="angle [deg]",
            scale=180.0 / math.pi,
            command_labels=("flexor", "extensor"),
        )

    def close(self) -> None:
        self.sample = -1

    def _time(self) -> float:
        return self.sample * self.sample_period

    def _reference(self) -> tuple[float, float]:
        desired = reference_at(self.trajectory.segments, self._time())
        return float(desired[0]), float(desired[1])

    def _error(self) -> float:
        return float(self.state[antagonist.ANGLE]) - self._reference()[0]

    def _observation(self) -> np.ndarray:
        s, row = self.sensors, self.noise[min(self.sample, self.noise.shape[0] - 1)]
        z = self.state
        desired, desired_rate = self._reference()
        values = (
            measure(z[antagonist.ANGLE], s.angle_resolution, s.angle_noise, row[0]),
            measure(z[antagonist.FLEXOR_PRESSURE], s.pressure_resolution, s.pressure_noise, row[1]),
            measure(z[antagonist.EXTENSOR_PRESSURE], s.pressure_resolution, s.pressure_noise, row[2]),
            desired,
            desired_rate,
            self.previous[0],
            self.previous[1],
        )
        return np.clip(
            np.array(values, dtype=np.float32), self.observation_space.low, self.observation_space.high
        )

    def _record(self) -> None:
        if self.render_mode == "rgb_array":
            self.history.add(self._time(), self.state[antagonist.ANGLE], self._reference()[0], self.applied)

    def _info(self) -> dict[str, Any]:
        return {"time": self._time(), "state": self.state.copy(), "error": self._error(), "status": 0}
