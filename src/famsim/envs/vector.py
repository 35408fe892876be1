"""famsim's environments many at once: ``num_envs`` stands stepped in one compiled call.

Gymnasium's synchronous vector environment steps one environment after the other, each
through Python: the stand's step, its sensors, the reference, the reward. Here the same work
for every environment is one compiled loop over the environments: :func:`step_stands` for
``famsim/Slider-v0`` (:class:`SliderVectorEnv`), which calls the slider rig's own
:func:`famsim.rigs.slider.advance` and the sensors' own functions in the order
:class:`famsim.stand.SimulatedStand` does, and :func:`step_joints` for ``famsim/Joint-v0``
(:class:`JointVectorEnv`), which calls :func:`famsim.rigs.antagonist.advance` as
:class:`famsim.envs.joint.JointEnv` does. The observations, rewards, terminations,
truncations and infos are bit-identical to the synchronous vector of single environments
with the same seeds (tests/envs/test_vector.py): no model is written here, the loop only
moves the per-step Python out of the way.

Made by ``gymnasium.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point",
**kwargs)`` (or :func:`famsim.envs.make_vector`), with the single environment's arguments.
Auto-reset is Gymnasium's default (``NEXT_STEP``): the step after an episode ends resets that
environment, returning its first observation with a reward of 0. ``infos`` holds arrays over
the environments (``"time"`` [s], ``"error"`` [m or rad], ``"status"``, ``"state"``, and the
slider's ``"command"`` [V]), each with its ``"_key"`` mask as Gymnasium's vector
environments do. No rendering: draw one single environment instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from famsim._jit import njit
from famsim.envs.base import FAILURE_REWARD
from famsim.envs.slider import SliderEnv
from famsim.plant import interaction_force
from famsim.rigs import antagonist, slider
from famsim.signal import (
    dead_band,
    delayed_command,
    jitter_steps,
    measure,
    noise_for,
    play,
    quantize,
    sensor_noise,
)
from famsim.trajectory import reference_at

SLIDER_OBSERVATION_SIZE = 6
JOINT_OBSERVATION_SIZE = 7


@njit(inline="never")
def observe(
    index: int,
    states: np.ndarray,
    samples_done: np.ndarray,
    noise: np.ndarray,
    previous_commands: np.ndarray,
    sensor_vector: np.ndarray,
    segments: np.ndarray,
    sample_period: float,
    p,
    observations: np.ndarray,
) -> float:
    """Environment ``index``'s observation (float64, before the space's float32 and clip)
    after its last step, as :class:`~famsim.envs.slider.SliderEnv` reads it; returns the
    reference contraction [m] at that sample."""
    sample = samples_done[index]
    time = sample * sample_period
    contraction = states[index, slider.CONTRACTION]
    tension = interaction_force(time, contraction, p)
    row = min(sample, noise.shape[1] - 1)
    desired = reference_at(segments, time)
    observations[index, 0] = measure(contraction, sensor_vector[0], sensor_vector[1], noise[index, row, 0])
    observations[index, 1] = measure(
        states[index, slider.PRESSURE], sensor_vector[2], sensor_vector[3], noise[index, row, 1]
    )
    observations[index, 2] = measure(tension, sensor_vector[4], sensor_vector[5], noise[index, row, 2])
    observations[index, 3] = desired[0]
    observations[index, 4] = desired[1]
    observations[index, 5] = previous_commands[index]
    return desired[0]


@njit
def step_stands(
    shares: np.ndarray,
    stepping: np.ndarray,
    states: np.ndarray,
    pending: np.ndarray,
    spools: np.ndarray,
    targets: np.ndarray,
    applied: np.ndarray,
    previous_commands: np.ndarray,
    samples_done: np.ndarray,
    noise: np.ndarray,
    jitter: np.ndarray,
    p,
    sensor_vector: np.ndarray,
    delay: int,
    shapes_command: bool,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    stages: int,
    steps: int,
    sample_period: float,
    dt: float,
    segments: np.ndarray,
    error_scale: float,
    command_penalty: float,
    rates: np.ndarray,
    no_record: np.ndarray,
    observations: np.ndarray,
    rewards: np.ndarray,
    statuses: np.ndarray,
    errors: np.ndarray,
    commands: np.ndarray,
) -> None:
    """One sample of every environment whose ``stepping`` is set, in place: the command
    ``share * max_command`` [V] through the command path and the valve, the rig advanced
    over the sample (:meth:`famsim.stand.SimulatedStand.step`'s order: DAC, delay, the
    valve's hysteresis and dead band, the late update), then the observation (float64),
    the reward, the status and the tracking error [m] (:class:`~famsim.envs.slider.SliderEnv`'s
    step). A failed environment (status != 0) keeps the state that broke the rig's check
    and gets no observation here (the caller makes it from the state)."""
    limit = p.valve.max_command
    lag = p.valve.lag_rate
    dac_resolution = sensor_vector[7]  # SensorSettings.to_vector's order
    dead = sensor_vector[8]
    hysteresis = sensor_vector[9]
    for index in range(shares.shape[0]):
        if not stepping[index]:
            continue
        share = min(max(shares[index], -1.0), 1.0)
        command = share * limit
        change = command - previous_commands[index]
        sent = quantize(command, dac_resolution) if dac_resolution > 0.0 else command
        now = delayed_command(pending[index], samples_done[index], delay, sent)
        applied[index] = now
        target = now
        if shapes_command:
            spools[index] = play(min(max(now, -limit), limit), spools[index], hysteresis)
            target = dead_band(spools[index], dead, limit)
        sample = samples_done[index]
        time = sample * sample_period
        late = jitter[index, sample]
        state = states[index]
        status = 0
        if late > 0:
            status, _ = slider.advance(
                time, targets[index], lag, p, dt, a, b, c, stages, late,
                rates, state, no_record, 0, 0,
            )  # fmt: skip
        if status == 0:
            status, _ = slider.advance(
                time + late * dt, target, lag, p, dt, a, b, c, stages, steps - late,
                rates, state, no_record, 0, 0,
            )  # fmt: skip
        targets[index] = target
        samples_done[index] = sample + 1
        previous_commands[index] = command  # the environment's, before the DAC
        commands[index] = command
        statuses[index] = status
        if status != 0:
            rewards[index] = FAILURE_REWARD
            continue
        desired = observe(
            index, states, samples_done, noise, previous_commands, sensor_vector, segments,
            sample_period, p, observations,
        )  # fmt: skip
        error = states[index, slider.CONTRACTION] - desired
        errors[index] = error
        ratio = error / error_scale
        activity = change / limit
        rewards[index] = -(ratio * ratio) - command_penalty * (0.0 + activity * activity)


@njit(inline="never")
def observe_joint(
    index: int,
    states: np.ndarray,
    samples_done: np.ndarray,
    noise: np.ndarray,
    previous_commands: np.ndarray,
    sensor_vector: np.ndarray,
    segments: np.ndarray,
    sample_period: float,
    observations: np.ndarray,
) -> float:
    """Joint environment ``index``'s observation (float64) as :class:`~famsim.envs.joint.JointEnv`
    reads it; returns its tracking error [rad]."""
    sample = samples_done[index]
    row = min(sample, noise.shape[1] - 1)
    desired = reference_at(segments, sample * sample_period)
    angle = states[index, antagonist.ANGLE]
    observations[index, 0] = measure(angle, sensor_vector[0], sensor_vector[1], noise[index, row, 0])
    observations[index, 1] = measure(
        states[index, antagonist.FLEXOR_PRESSURE], sensor_vector[2], sensor_vector[3], noise[index, row, 1]
    )
    observations[index, 2] = measure(
        states[index, antagonist.EXTENSOR_PRESSURE], sensor_vector[2], sensor_vector[3], noise[index, row, 2]
    )
    observations[index, 3] = desired[0]
    observations[index, 4] = desired[1]
    observations[index, 5] = previous_commands[index, 0]
    observations[index, 6] = previous_commands[index, 1]
    return angle - desired[0]


@njit
def step_joints(
    shares: np.ndarray,
    stepping: np.ndarray,
    states: np.ndarray,
    pending: np.ndarray,
    previous_commands: np.ndarray,
    samples_done: np.ndarray,
    noise: np.ndarray,
    p,
    limits: np.ndarray,
    sensor_vector: np.ndarray,
    delay: int,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    stages: int,
    steps: int,
    sample_period: float,
    dt: float,
    segments: np.ndarray,
    error_scale: float,
    command_penalty: float,
    work: np.ndarray,
    observations: np.ndarray,
    rewards: np.ndarray,
    statuses: np.ndarray,
    errors: np.ndarray,
) -> None:
    """One sample of every joint environment whose ``stepping`` is set, in place, in
    :meth:`famsim.envs.joint.JointEnv.step`'s order: the two commands (delayed by ``delay``
    samples, :func:`famsim.signal.delayed_command`), the rig's :func:`famsim.rigs.antagonist.advance` over the sample,
    then the observation (float64), the reward, the status and the error [rad]."""
    for index in range(shares.shape[0]):
        if not stepping[index]:
            continue
        flexor = min(max(shares[index, 0], -1.0), 1.0) * limits[0]
        extensor = min(max(shares[index, 1], -1.0), 1.0) * limits[1]
        change_f = flexor - previous_commands[index, 0]
        change_e = extensor - previous_commands[index, 1]
        sample = samples_done[index]
        applied_f = delayed_command(pending[index, 0], sample, delay, flexor)
        applied_e = delayed_command(pending[index, 1], sample, delay, extensor)
        status, _ = antagonist.advance(
            sample * sample_period, applied_f, applied_e, p, dt, a, b, c, stages, steps,
            states[index], work,
        )  # fmt: skip
        samples_done[index] = sample + 1
        previous_commands[index, 0], previous_commands[index, 1] = flexor, extensor
        statuses[index] = status
        error = observe_joint(
            index, states, samples_done, noise, previous_commands, sensor_vector, segments,
            sample_period, observations,
        )  # fmt: skip
        errors[index] = error
        if status != 0:
            rewards[index] = FAILURE_REWARD
            continue
        ratio = error / error_scale
        share_f = change_f / limits[0]
        share_e = change_e / limits[1]
        rewards[index] = -(ratio * ratio) - command_penalty * ((0.0 + share_f * share_f) + share_e * share_e)


class _CompiledVector(VectorEnv):
    """What the compiled vectors share: seeds (one generator per environment, drawn from as
    a single environment's ``np_random`` is), ``NEXT_STEP`` auto-reset, the infos' masks.
    A subclass makes its ``template`` single environment, its arrays, and
    ``_reset_one(index)``, ``_advance(shares, stepping)`` and ``_info_values()``."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def _set_up(self, num_envs: int, template: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a whole number of at least 1 (got {num_envs!r})")
        self.template = template
        self.num_envs = int(num_envs)
        self.render_mode = None
        self.single_action_space = template.action_space
        self.single_observation_space = template.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._low = template.observation_space.low
        self._high = template.observation_space.high
        count = self.num_envs
        self._samples_done = np.full(count, -1, dtype=np.int64)
        self._rewards = np.zeros(count)
        self._statuses = np.zeros(count, dtype=np.int64)
        self._errors = np.zeros(count)
        self._autoreset = np.zeros(count, dtype=bool)
        self._generators = [seeding.np_random(None)[0] for _ in range(count)]

    @staticmethod
    def _refuse_rendering(kwargs: dict[str, Any]) -> None:
        if kwargs.get("render_mode") is not None:
            raise ValueError(
                "the compiled vector environment does not render; make one single environment "
                "with render_mode='rgb_array' to draw an episode"
            )
        kwargs.pop("render_mode", None)
        kwargs.pop("max_episode_steps", None)  # the trajectory's end truncates

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):  # noqa: ANN201
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + index for index in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"give {self.num_envs} seeds, one per environment (got {len(seeds)})")
        for index, each in enumerate(seeds):
            if each is not None:
                self._generators[index] = seeding.np_random(int(each))[0]
            self._reset_one(index)
        self._autoreset[:] = False
        return self._space_observations(), self._infos()

    def step(self, actions):  # noqa: ANN001, ANN201
        if np.any(self._samples_done < 0):
            raise RuntimeError("reset the vector environment before stepping it")
        width = self.single_action_space.shape[0]
        shares = np.asarray(actions, dtype=float).reshape(self.num_envs, -1)[:, :width].copy()
        if not np.all(np.isfinite(shares)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(shares), axis=1))[0])
            raise ValueError(f"the action of environment {bad} must be finite (got {shares[bad]!r})")
        stepping = ~self._autoreset
        if np.any(stepping & (self._samples_done >= self.template_samples)):
            raise RuntimeError("an environment was stepped past its trajectory's end without a reset")
        self._advance(shares, stepping)
        failed = stepping & (self._statuses != 0)
        terminations = failed.copy()
        truncations = stepping & ~failed & (self._samples_done >= self.template_samples)
        for index in np.flatnonzero(self._autoreset):
            self._reset_one(index)
        observations = self._space_observations()
        for index in np.flatnonzero(failed):
            observations[index] = self._failed_observation(index, observations[index])
        rewards = self._rewards.copy()
        rewards[~stepping] = 0.0
        infos = self._infos()
        self._autoreset = terminations | truncations
        return observations, rewards, terminations, truncations, infos

    def close_extras(self, **kwargs: Any) -> None:
        self._samples_done[:] = -1

    def _noise_seed(self, index: int) -> int:
        """The sensor-noise seed a single environment's ``reset`` draws from its generator."""
        return int(self._generators[index].integers(0, 2**31 - 1))

    def _space_observations(self) -> np.ndarray:
        observations = self._observations.astype(np.float32)
        np.clip(observations, self._low, self._high, out=observations)
        return observations

    def _infos(self) -> dict[str, np.ndarray]:
        mask = np.ones(self.num_envs, dtype=bool)
        infos: dict[str, np.ndarray] = {}
        for key, value in self._info_values().items():
            infos[key] = value
            infos[f"_{key}"] = mask.copy()
        return infos


class SliderVectorEnv(_CompiledVector):
    """``num_envs`` :class:`~famsim.envs.slider.SliderEnv` s of one stand and task, stepped
    in one compiled call (module docstring). The other arguments are
    :class:`~famsim.envs.slider.SliderEnv`'s (``render_mode`` must be None)."""

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        from famsim.faults import no_faults

        self._refuse_rendering(kwargs)
        template = SliderEnv(**kwargs)
        self._set_up(num_envs, template)
        stand = template.stand
        self._stand = stand
        self.template_samples = stand.samples
        self._plant = no_faults(template.plant).plant_variants[0]  # SliderEnv's stand has no faults
        self._sensor_vector = stand.sensors.to_vector()
        self._segments = template.trajectory.segments
        count, rows = self.num_envs, stand.samples + 1
        self._rest: np.ndarray | None = None
        self.states = np.full((count, slider.STATE_COUNT), np.nan)
        # the commands waiting out the delay, a ring per environment
        self._pending = np.zeros((count, max(int(stand.sensors.delay_samples), 1)))
        self._spools = np.zeros(count)
        self._targets = np.zeros(count)
        self._applied = np.zeros(count)
        self._previous = np.zeros(count)
        self._noise = np.zeros((count, rows, 3))
        self._jitter = np.zeros((count, rows), dtype=np.int64)
        self._observations = np.zeros((count, SLIDER_OBSERVATION_SIZE))
        self._commands = np.zeros(count)
        self._rates = slider.stage_rates()
        self._no_record = np.empty((0, slider.STATE_COUNT))

    def _advance(self, shares: np.ndarray, stepping: np.ndarray) -> None:
        a, b, c, stages = self._stand.tableau
        sensors = self._stand.sensors
        step_stands(
            shares[:, 0].copy(), stepping, self.states, self._pending, self._spools, self._targets,
            self._applied, self._previous, self._samples_done, self._noise, self._jitter,
            self._plant, self._sensor_vector, int(sensors.delay_samples),
            sensors.shapes_command, a, b, c, stages, self._stand.steps,
            self._stand.sample_period, self._stand.dt, self._segments,
            self.template.error_scale, self.template.command_penalty, self._rates,
            self._no_record, self._observations, self._rewards, self._statuses,
            self._errors, self._commands,
        )  # fmt: skip

    def _reset_one(self, index: int) -> None:
        """:meth:`famsim.stand.SimulatedStand.reset` for one environment, with its seed drawn
        as :meth:`SliderEnv.reset` draws it."""
        from famsim.closed_loop import resting_state

        stand = self._stand
        noise_seed = self._noise_seed(index)
        self._noise[index] = noise_for(stand.sensors, stand.samples + 1, noise_seed)
        self._jitter[index] = jitter_steps(
            stand.sensors, stand.samples + 1, stand.dt, stand.steps, noise_seed
        )
        if self._rest is None:
            rest = resting_state(self._plant, stand.initial_position)
            slider.enforce_stop(rest, self._plant)
            self._rest = rest
        self.states[index] = self._rest
        self._pending[index] = 0.0
        self._spools[index] = 0.0
        self._targets[index] = 0.0
        self._applied[index] = 0.0
        self._previous[index] = 0.0
        self._samples_done[index] = 0
        self._statuses[index] = 0
        self._rewards[index] = 0.0
        self._commands[index] = 0.0
        desired = observe(
            index, self.states, self._samples_done, self._noise, self._previous,
            self._sensor_vector, self._segments, stand.sample_period, self._plant,
            self._observations,
        )  # fmt: skip
        self._errors[index] = self.states[index, slider.CONTRACTION] - desired

    def _failed_observation(self, index: int, observation: np.ndarray) -> np.ndarray:
        """:meth:`SliderEnv._observation_from_state`: the stand gives no reading after a failure."""
        z = np.nan_to_num(self.states[index], nan=0.0, posinf=0.0, neginf=0.0)
        desired = reference_at(self._segments, self._samples_done[index] * self._stand.sample_period)
        self._errors[index] = float(self.states[index, slider.CONTRACTION]) - float(desired[0])
        values = (z[0], z[2], 0.0, float(desired[0]), float(desired[1]), self._commands[index])
        return np.clip(np.array(values, dtype=np.float32), self._low, self._high)

    def _info_values(self) -> dict[str, np.ndarray]:
        return {
            "time": self._samples_done * self._stand.sample_period,
            "state": self.states.copy(),
            "error": self._errors.copy(),
            "command": self._commands.copy(),
            "status": self._statuses.copy(),
        }


class JointVectorEnv(_CompiledVector):
    """``num_envs`` :class:`~famsim.envs.joint.JointEnv` s of one rig and task, stepped in
    one compiled call (:func:`step_joints`; the module docstring says what is the same).
    The other arguments are :class:`~famsim.envs.joint.JointEnv`'s (``render_mode`` must be
    None)."""

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        from famsim.envs.joint import JointEnv

        self._refuse_rendering(kwargs)
        template = JointEnv(**kwargs)
        self._set_up(num_envs, template)
        self.template_samples = template.samples
        sensors = template.sensors
        self._sensor_vector = np.array(
            [
                sensors.angle_resolution,
                sensors.angle_noise,
                sensors.pressure_resolution,
                sensors.pressure_noise,
            ]
        )
        self._noisy = sensors.angle_noise > 0.0 or sensors.pressure_noise > 0.0
        self._segments = template.trajectory.segments
        count, rows = self.num_envs, template.samples + 1
        self.states = np.full((count, antagonist.STATE_COUNT), np.nan)
        # each muscle's commands waiting out the delay, a ring per environment
        self._pending = np.zeros((count, 2, max(int(template.sensors.delay_samples), 1)))
        self._previous = np.zeros((count, 2))
        self._noise = np.zeros((count, rows, 3))
        self._observations = np.zeros((count, JOINT_OBSERVATION_SIZE))
        self._work = antagonist.work_array()

    def _advance(self, shares: np.ndarray, stepping: np.ndarray) -> None:
        env = self.template
        a, b, c, stages = env.tableau
        step_joints(
            shares, stepping, self.states, self._pending, self._previous, self._samples_done,
            self._noise, env.parameters, env.limits, self._sensor_vector,
            int(env.sensors.delay_samples), a, b, c, stages, env.steps, env.sample_period,
            env.dt, self._segments, env.error_scale, env.command_penalty, self._work,
            self._observations, self._rewards, self._statuses, self._errors,
        )  # fmt: skip

    def _reset_one(self, index: int) -> None:
        """:meth:`JointEnv.reset` for one environment."""
        env = self.template
        noise_seed = self._noise_seed(index)
        if self._noisy:
            self._noise[index] = sensor_noise(env.samples + 1, noise_seed)
        else:
            self._noise[index] = 0.0
        state = env.rest.copy()
        antagonist.enforce_limits(state, env.parameters)
        self.states[index] = state
        self._pending[index] = 0.0
        self._previous[index] = 0.0
        self._samples_done[index] = 0
        self._statuses[index] = 0
        self._rewards[index] = 0.0
        self._errors[index] = observe_joint(
            index, self.states, self._samples_done, self._noise, self._previous,
            self._sensor_vector, self._segments, env.sample_period, self._observations,
        )  # fmt: skip

    def _failed_observation(self, index: int, observation: np.ndarray) -> np.ndarray:
        """:class:`JointEnv`'s observation after a failure: its reading with NaN made 0."""
        return np.clip(np.nan_to_num(observation, nan=0.0), self._low, self._high)

    def _info_values(self) -> dict[str, np.ndarray]:
        return {
            "time": self._samples_done * self.template.sample_period,
            "state": self.states.copy(),
            "error": self._errors.copy(),
            "status": self._statuses.copy(),
        }


__all__ = ["JointVectorEnv", "SliderVectorEnv", "step_joints", "step_stands"]
