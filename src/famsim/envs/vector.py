"""``famsim/Slider-v0`` many at once: ``num_envs`` slider stands stepped in one compiled call.

Gymnasium's synchronous vector environment (:func:`famsim.envs.make_vector` with
``vectorization_mode="sync"``) steps one :class:`famsim.envs.slider.SliderEnv` after the
other, each through Python: the stand's step, its sensors, the reference, the reward. Here
the same work for every environment is one compiled loop over the environments
(:func:`step_stands`), which calls the slider rig's own :func:`famsim.rigs.slider.advance`
and the sensors' own functions in the order :class:`famsim.stand.SimulatedStand` does. The
observations, rewards, terminations and truncations are bit-identical to the synchronous
vector of :class:`~famsim.envs.slider.SliderEnv` with the same seeds
(tests/envs/test_vector.py): no model is written here, the loop only moves the per-step
Python out of the way.

Made by ``gymnasium.make_vec("famsim/Slider-v0", num_envs=N,
vectorization_mode="vector_entry_point", **kwargs)`` (or :func:`famsim.envs.make_vector`),
with :class:`~famsim.envs.slider.SliderEnv`'s arguments. Auto-reset is Gymnasium's default
(``NEXT_STEP``): the step after an episode ends resets that environment, returning its first
observation with a reward of 0. ``infos`` holds arrays over the environments (``"time"``
[s], ``"error"`` [m], ``"command"`` [V], ``"status"``, ``"state"``), each with its
``"_key"`` mask as Gymnasium's vector environments do. No rendering: draw one
:class:`~famsim.envs.slider.SliderEnv` instead.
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
from famsim.rigs import slider
from famsim.signal import dead_band, jitter_steps, measure, noise_for, play, quantize
from famsim.trajectory import reference_at

OBSERVATION_SIZE = 6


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
    delayed: bool,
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
        now = sent
        if delayed:
            now = pending[index]
            pending[index] = sent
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


class SliderVectorEnv(VectorEnv):
    """``num_envs`` :class:`~famsim.envs.slider.SliderEnv` s of one stand and task, stepped
    in one compiled call (module docstring). The other arguments are
    :class:`~famsim.envs.slider.SliderEnv`'s (``render_mode`` must be None)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a whole number of at least 1 (got {num_envs!r})")
        if kwargs.get("render_mode") is not None:
            raise ValueError(
                "the compiled vector environment does not render; make one famsim/Slider-v0 "
                "with render_mode='rgb_array' to draw an episode"
            )
        kwargs.pop("render_mode", None)
        kwargs.pop("max_episode_steps", None)  # the trajectory's end truncates
        template = SliderEnv(**kwargs)
        self.template = template
        self.num_envs = int(num_envs)
        self.render_mode = None
        self.single_action_space = template.action_space
        self.single_observation_space = template.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        from famsim.faults import no_faults

        stand = template.stand
        self._stand = stand
        self._plant = no_faults(template.plant).plant_variants[0]  # SliderEnv's stand has no faults
        self._sensor_vector = stand.sensors.to_vector()
        self._segments = template.trajectory.segments
        self._low, self._high = template._low, template._high
        count, rows = self.num_envs, stand.samples + 1
        self._rest: np.ndarray | None = None
        self.states = np.full((count, slider.STATE_COUNT), np.nan)
        self._pending = np.zeros(count)
        self._spools = np.zeros(count)
        self._targets = np.zeros(count)
        self._applied = np.zeros(count)
        self._previous = np.zeros(count)
        self._samples_done = np.full(count, -1, dtype=np.int64)
        self._noise = np.zeros((count, rows, 3))
        self._jitter = np.zeros((count, rows), dtype=np.int64)
        self._observations = np.zeros((count, OBSERVATION_SIZE))
        self._rewards = np.zeros(count)
        self._statuses = np.zeros(count, dtype=np.int64)
        self._errors = np.zeros(count)
        self._commands = np.zeros(count)
        self._autoreset = np.zeros(count, dtype=bool)
        self._rates = slider.stage_rates()
        self._no_record = np.empty((0, slider.STATE_COUNT))
        self._generators = [seeding.np_random(None)[0] for _ in range(count)]

    # -- Gymnasium API ---------------------------------------------------------------------------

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
        observations = self._space_observations()
        return observations, self._infos(np.ones(self.num_envs, dtype=bool))

    def step(self, actions):  # noqa: ANN001, ANN201
        if np.any(self._samples_done < 0):
            raise RuntimeError("reset the vector environment before stepping it")
        shares = np.asarray(actions, dtype=float).reshape(self.num_envs, -1)[:, 0].copy()
        if not np.all(np.isfinite(shares)):
            bad = int(np.flatnonzero(~np.isfinite(shares))[0])
            raise ValueError(f"the action of environment {bad} must be finite (got {shares[bad]!r})")
        stepping = ~self._autoreset
        if np.any(stepping & (self._samples_done >= self._stand.samples)):
            raise RuntimeError("an environment was stepped past its trajectory's end without a reset")
        a, b, c, stages = self._stand.tableau
        sensors = self._stand.sensors
        step_stands(
            shares, stepping, self.states, self._pending, self._spools, self._targets,
            self._applied, self._previous, self._samples_done, self._noise, self._jitter,
            self._plant, self._sensor_vector, int(sensors.delay_samples) == 1,
            sensors.shapes_command, a, b, c, stages, self._stand.steps,
            self._stand.sample_period, self._stand.dt, self._segments,
            self.template.error_scale, self.template.command_penalty, self._rates,
            self._no_record, self._observations, self._rewards, self._statuses,
            self._errors, self._commands,
        )  # fmt: skip
        failed = stepping & (self._statuses != 0)
        terminations = failed.copy()
        truncations = stepping & ~failed & (self._samples_done >= self._stand.samples)
        for index in np.flatnonzero(self._autoreset):
            self._reset_one(index)
            self._rewards[index] = 0.0
        observations = self._space_observations()
        for index in np.flatnonzero(failed):
            observations[index] = self._failed_observation(index)
        rewards = self._rewards.copy()
        rewards[~stepping] = 0.0
        infos = self._infos(np.ones(self.num_envs, dtype=bool))
        self._autoreset = terminations | truncations
        return observations, rewards, terminations, truncations, infos

    def close_extras(self, **kwargs: Any) -> None:
        self._samples_done[:] = -1

    # -- helpers -----------------------------------------------------------------------------

    def _reset_one(self, index: int) -> None:
        """:meth:`famsim.stand.SimulatedStand.reset` for one environment, with its seed drawn
        from its generator as :meth:`SliderEnv.reset` draws it."""
        from famsim.closed_loop import resting_state

        stand = self._stand
        noise_seed = int(self._generators[index].integers(0, 2**31 - 1))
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
        self._commands[index] = 0.0
        desired = observe(
            index, self.states, self._samples_done, self._noise, self._previous,
            self._sensor_vector, self._segments, stand.sample_period, self._plant,
            self._observations,
        )  # fmt: skip
        self._errors[index] = self.states[index, slider.CONTRACTION] - desired

    def _space_observations(self) -> np.ndarray:
        observations = self._observations.astype(np.float32)
        np.clip(observations, self._low, self._high, out=observations)
        return observations

    def _failed_observation(self, index: int) -> np.ndarray:
        """:meth:`SliderEnv._observation_from_state` for a failed environment."""
        z = np.nan_to_num(self.states[index], nan=0.0, posinf=0.0, neginf=0.0)
        desired = reference_at(self._segments, self._samples_done[index] * self._stand.sample_period)
        self._errors[index] = float(self.states[index, slider.CONTRACTION]) - float(desired[0])
        values = (z[0], z[2], 0.0, float(desired[0]), float(desired[1]), self._commands[index])
        return np.clip(np.array(values, dtype=np.float32), self._low, self._high)

    def _infos(self, mask: np.ndarray) -> dict[str, np.ndarray]:
        period = self._stand.sample_period
        values = {
            "time": self._samples_done * period,
            "state": self.states.copy(),
            "error": self._errors.copy(),
            "command": self._commands.copy(),
            "status": self._statuses.copy(),
        }
        infos: dict[str, np.ndarray] = {}
        for key, value in values.items():
            infos[key] = value
            infos[f"_{key}"] = mask.copy()
        return infos


__all__ = ["SliderVectorEnv", "step_stands"]
