"""Rigs: what a muscle (or two) is mounted in, as one module each.

A rig module declares its ``NAME``, named states, inputs and outputs with their units, its
parameter type (``PARAMETERS``), a compiled ``rhs(t, z, u, p)`` over the compiled
parameters, its measurable ``outputs(t, z, p)``, its hard stops (``enforce_stop``, applied
after every integrator step), its limits (``check_state``, a failure code) and a compiled
fixed-step ``advance``. ``slider`` is one muscle on a slider; ``antagonist`` two muscles on a
pulley driving a revolute joint (docs/joint.md), whose rig files (``joint-pam-23mm``,
``joint-ham-a12``) name their muscle presets. Everything that evolves in time is a state, the valve's lag
included, so that what is simulated is exactly what is linearised (python-control's
``nlsys`` with named signals).

A new rig is one module plus one line in :data:`RIGS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from famsim.rigs import antagonist, slider


@dataclass(frozen=True)
class Rig:
    """A rig's declaration, read off its module."""

    name: str
    module: ModuleType
    state_names: tuple[str, ...]
    state_units: tuple[str, ...]
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    parameters: type
    rhs: Callable[..., Any]
    outputs: Callable[..., Any]

    @classmethod
    def from_module(cls, module: ModuleType) -> Rig:
        return cls(
            module.NAME,
            module,
            module.STATE_NAMES,
            module.STATE_UNITS,
            module.INPUT_NAMES,
            module.INPUT_UNITS,
            module.OUTPUT_NAMES,
            module.OUTPUT_UNITS,
            module.PARAMETERS,
            module.rhs,
            module.outputs,
        )

    @property
    def state_count(self) -> int:
        return len(self.state_names)


RIGS: dict[str, Rig] = {rig.name: rig for rig in (Rig.from_module(slider), Rig.from_module(antagonist))}
"""Every rig famsim knows, by name."""


def rig(name: str) -> Rig:
    """The rig called ``name``; a clear error listing the choices otherwise."""
    try:
        return RIGS[name]
    except KeyError:
        raise ValueError(f"unknown rig {name!r}; choose one of {', '.join(RIGS)}") from None
