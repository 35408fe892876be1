"""What famsim's environments share: the reward, the history they draw, and the drawing.

**Reward** (per sample, dimensionless): ``-(e / error_scale)^2 - command_penalty *
sum((u_k - u_{k-1}) / u_max)^2``: the tracking error ``e`` of the true position (contraction
[m] or angle [rad]) against the reference, and a command-activity penalty on the command's
change per sample as a share of its limit, the per-sample form of
:func:`famsim.metrics.command_activity`'s total variation (a command that chatters between
the valve's limits pays 4 ``command_penalty`` a sample). A run that breaks the rig's limits
ends (terminated) with ``failure_reward`` for that step.
"""

from __future__ import annotations

import numpy as np

FAILURE_REWARD = -100.0
"""The reward of the step on which the rig leaves its physical range (the episode ends)."""


def reward(error: float, error_scale: float, changes, limits, penalty: float) -> float:  # noqa: ANN001
    """``-(error / error_scale)^2 - penalty * sum((change / limit)^2)`` over the inputs
    (module docstring); plain floats, since it runs every step."""
    # squares as products, not ``** 2``: Python's power calls libm's pow, which misses the
    # correctly rounded square in about 1 case in 1,000; a product is what compiled code
    # (famsim.envs.vector) computes, so both give the same bits
    activity = 0.0
    for change, limit in zip(changes, limits):
        share = float(change) / float(limit)
        activity += share * share
    ratio = error / error_scale
    return -(ratio * ratio) - penalty * activity


class History:
    """The run so far, for ``render_mode="rgb_array"``: time [s], true and desired position,
    and the commands [V]."""

    def __init__(self, inputs: int) -> None:
        self.inputs = inputs
        self.clear()

    def clear(self) -> None:
        self.time: list[float] = []
        self.actual: list[float] = []
        self.desired: list[float] = []
        self.commands: list[np.ndarray] = []

    def add(self, time: float, actual: float, desired: float, commands: np.ndarray) -> None:
        self.time.append(float(time))
        self.actual.append(float(actual))
        self.desired.append(float(desired))
        self.commands.append(np.array(commands, dtype=float))


def draw(
    history: History, *, position_label: str, scale: float, command_labels: tuple[str, ...]
) -> np.ndarray:
    """The run so far as an RGB image ``(height, width, 3)`` uint8, in the seed's style:
    desired and actual on top, the commands below (matplotlib, off screen)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.4, 4.8), dpi=80)
    canvas = FigureCanvasAgg(figure)
    top, bottom = figure.subplots(2, 1, sharex=True)
    time = np.array(history.time)
    if time.size:
        top.plot(time, np.array(history.desired) * scale, "k--", label="desired")
        top.plot(time, np.array(history.actual) * scale, "b-", label="actual")
        commands = np.array(history.commands).reshape(time.size, -1)
        for column, label in enumerate(command_labels):
            bottom.plot(time, commands[:, column], label=label)
        top.legend(loc="upper right", fontsize=8)
        bottom.legend(loc="upper right", fontsize=8)
    top.set_ylabel(position_label)
    bottom.set_ylabel("command [V]")
    bottom.set_xlabel("time [s]")
    figure.tight_layout()
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[:, :, :3]
    return np.ascontiguousarray(image, dtype=np.uint8)
