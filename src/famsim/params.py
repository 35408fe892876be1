"""The plant's parameters: a tree of frozen dataclasses in SI units, each field declared once.

:class:`PlantParameters` is what users, files and code outside the inner loop see. Every
field is made by :func:`famsim.fields.declared` with its unit, TOML key, bounds and
description; the TOML reader, ``famsim show``, the sweep's field names, the fit's names and
the README's parameter reference are generated from those declarations (:mod:`famsim.fields`).
Compiled code reads the same tree's compiled mirror by name (``p.tube.c1``), made by
:meth:`PlantParameters.compiled`; model choices are enums here and their integer codes there.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import IntEnum

from famsim.fields import ALL, compile_tree, declared, pad_to
from famsim.geometry import BraidGeometry
from famsim.muscle.end_effects import EndModel

STANDARD_GRAVITY: float = 9.80665  # m/s^2
GAS_CONSTANT_AIR: float = 287.058  # J/(kg K)


class StiffnessModel(IntEnum):
    """Tube stiffness (MODEL.md section 3)."""

    LINEAR = 0  #: ``F_s = k x`` [seed 6.19]
    MOONEY_RIVLIN = 1  #: Mooney-Rivlin tube plus the C3 constraint force [reconstructed 4.22]
    PIECEWISE = 2  #: Mooney-Rivlin for x > 0, linear for x <= 0, no hard stop [seed 9.1]


class FrictionModel(IntEnum):
    """Kinetic friction between braid and tube (MODEL.md section 3)."""

    NONE = 0
    SEED = 1  #: ``mu_k N A_b P v_rel`` with ``mu_k`` in s/m [reconstructed from seed 6.36]
    COULOMB = 2  #: ``mu_k N A_b P tanh(v_rel / v_s)``, ``mu_k`` dimensionless


class FluidKind(IntEnum):
    PNEUMATIC = 0
    HYDRAULIC = 1


class ValveModel(IntEnum):
    LINEAR = 0  #: pneumatic, ``mdot = Psi u`` [seed 6.23] limited at supply and exhaust
    ORIFICE = 1  #: pneumatic, compressible orifice (ISO 6358) with area proportional to |u|
    SERVO = 2  #: hydraulic, ``Q = K_av u C_D sqrt(2 dP / rho)`` [seed 6.37]


class Mounting(IntEnum):
    """Which way gravity acts on the moving mass."""

    HORIZONTAL = 0  #: no gravity along the axis
    HANGING = 1  #: the mass hangs below the muscle: gravity stretches it
    STANDING = 2  #: the mass sits above the muscle: gravity helps it contract


MAX_DISTURBANCE_POINTS = 32
"""Most points of a scripted disturbance (the compiled mirror pads the table to this length)."""


MOONEY_RIVLIN_TUBES = ("mooney-rivlin", "piecewise")
FRICTION_MODELS = ("seed", "coulomb")


@dataclass(frozen=True)
class TubeParameters:
    """Rubber tube stiffness: the linear model's ``stiffness``; Mooney-Rivlin's ``c1``, ``c2``,
    ``c3`` and ``wall_thickness``; the piecewise model's extension stiffness and damping."""

    model: StiffnessModel = declared(
        unit=None, example='"mooney-rivlin"', description="tube stiffness model", selector=True, needed_by=ALL
    )
    stiffness: float = declared(
        0.0,
        unit="N/m",
        example='"3 N/mm"',
        description="k, linear tube stiffness [seed 6.19]",
        minimum=0.0,
        needed_by=("linear",),
        allowed_by=("linear",),
    )
    c1: float = declared(
        0.0,
        unit="Pa",
        example='"0.2 MPa"',
        description="Mooney-Rivlin C1",
        minimum=0.0,
        needed_by=MOONEY_RIVLIN_TUBES,
        allowed_by=MOONEY_RIVLIN_TUBES,
    )
    c2: float = declared(
        0.0,
        unit="Pa",
        example='"0.02 MPa"',
        description="Mooney-Rivlin C2",
        minimum=0.0,
        needed_by=MOONEY_RIVLIN_TUBES,
        allowed_by=MOONEY_RIVLIN_TUBES,
    )
    c3: float = declared(
        0.0,
        unit="",
        example="0.5",
        description="C3, the braid's constraint on the tube [reconstructed 4.22]",
        minimum=0.0,
        needed_by=MOONEY_RIVLIN_TUBES,
        allowed_by=MOONEY_RIVLIN_TUBES,
    )
    c20: float = declared(
        0.0,
        unit="Pa",
        example='"0.05 MPa"',
        description="C20, the second-order term C20 (I1 - 3)^2 of the tube's strain energy [Yeoh 1993]; "
        "0: Mooney-Rivlin alone; negative softens at moderate strain, as in Yeoh's own fits",
        allowed_by=MOONEY_RIVLIN_TUBES,
    )
    wall_thickness: float = declared(
        0.0,
        unit="m",
        example='"1.5 mm"',
        description="t, tube wall thickness",
        minimum=0.0,
        strict=True,
        needed_by=MOONEY_RIVLIN_TUBES,
        allowed_by=MOONEY_RIVLIN_TUBES,
    )
    extension_stiffness: float = declared(
        0.0,
        unit="N/m",
        example='"260 N/mm"',
        description="stiffness for x <= 0 (piecewise model, seed 9.1)",
        minimum=0.0,
        strict=True,
        needed_by=("piecewise",),
        allowed_by=("piecewise",),
    )
    extension_damping: float = declared(
        0.0,
        unit="N*s/m",
        example='"500 N*s/m"',
        description="damping for x < 0 (piecewise model)",
        minimum=0.0,
        needed_by=("piecewise",),
        allowed_by=("piecewise",),
    )


@dataclass(frozen=True)
class FrictionParameters:
    """Braid-on-tube kinetic friction."""

    model: FrictionModel = declared(
        FrictionModel.NONE,
        unit=None,
        example='"seed"',
        description="friction model (default none)",
        selector=True,
    )
    coefficient: float = declared(
        0.0,
        unit="s/m",
        example='"0.05 s/m" (seed) or 0.3 (coulomb)',
        description="mu_k: [s/m] in the seed form, [-] in the Coulomb form",
        minimum=0.0,
        needed_by=FRICTION_MODELS,
        allowed_by=FRICTION_MODELS,
    )
    contact_points: float = declared(
        0.0,
        unit="",
        example="48",
        description="N, braid crossings touching the tube",
        minimum=0.0,
        strict=True,
        integer=True,
        needed_by=FRICTION_MODELS,
        allowed_by=FRICTION_MODELS,
    )
    contact_area: float = declared(
        0.0,
        unit="m^2",
        example='"1 mm^2"',
        description="A_b, contact area of one crossing",
        minimum=0.0,
        strict=True,
        needed_by=FRICTION_MODELS,
        allowed_by=FRICTION_MODELS,
    )
    smoothing_velocity: float = declared(
        0.0,
        unit="m/s",
        example='"1 mm/s"',
        description="v_s, tanh smoothing of the Coulomb form",
        minimum=0.0,
        strict=True,
        needed_by=("coulomb",),
        allowed_by=("coulomb",),
    )


@dataclass(frozen=True)
class BraidParameters:
    """Braid fibres, used when ``deformation`` is on (the braid stretches under load)."""

    deformation: bool = declared(
        False, unit=None, example="true", description="the braid stretches under load"
    )
    fiber_count: float = declared(
        0.0, unit="", example="48", description="N_b, number of yarns", minimum=0.0, strict=True, integer=True
    )
    fiber_area: float = declared(
        0.0,
        unit="m^2",
        example='"0.25 mm^2"',
        description="A_f, cross-section of one yarn",
        minimum=0.0,
        strict=True,
    )
    fiber_modulus: float = declared(
        0.0,
        unit="Pa",
        example='"70 GPa"',
        description="E_f, the yarn's Young's modulus",
        minimum=0.0,
        strict=True,
    )


PNEUMATIC_ONLY = ("pneumatic",)
HYDRAULIC_ONLY = ("hydraulic",)


@dataclass(frozen=True)
class FluidParameters:
    """Working fluid. Pressures are gauge [Pa] except ``atmospheric_pressure`` (absolute);
    ``rated_pressure`` is the pressure at which ``max_stroke`` is quoted."""

    kind: FluidKind = declared(
        unit=None, example='"pneumatic"', description="working fluid", selector=True, needed_by=ALL
    )
    supply_pressure: float = declared(
        unit="Pa",
        example='"620 kPa"',
        description="supply pressure (gauge)",
        minimum=0.0,
        strict=True,
        needed_by=ALL,
    )
    rated_pressure: float = declared(
        unit="Pa",
        example='"620 kPa"',
        description="pressure the stroke is quoted at (gauge)",
        minimum=0.0,
        strict=True,
        needed_by=ALL,
    )
    atmospheric_pressure: float = declared(
        101_325.0,
        unit="Pa",
        example='"101.325 kPa"',
        description="ambient pressure (absolute)",
        minimum=0.0,
        strict=True,
        needed_by=ALL,
    )
    polytropic_index: float = declared(
        1.0,
        unit="",
        example="1.0",
        description="gamma, polytropic index of the gas",
        minimum=1.0,
        needed_by=PNEUMATIC_ONLY,
        allowed_by=PNEUMATIC_ONLY,
    )
    gas_constant: float = declared(
        GAS_CONSTANT_AIR,
        unit="J/(kg*K)",
        example='"287.058 J/(kg*K)"',
        description="R, specific gas constant",
        minimum=0.0,
        strict=True,
        allowed_by=PNEUMATIC_ONLY,
    )
    temperature: float = declared(
        293.15,
        unit="K",
        example='"293.15 K"',
        description="T, gas temperature",
        minimum=0.0,
        strict=True,
        needed_by=PNEUMATIC_ONLY,
        allowed_by=PNEUMATIC_ONLY,
    )
    bulk_modulus: float = declared(
        0.0,
        unit="Pa",
        example='"1 GPa"',
        description="beta, bulk modulus of the liquid",
        minimum=0.0,
        strict=True,
        needed_by=HYDRAULIC_ONLY,
        allowed_by=HYDRAULIC_ONLY,
    )
    density: float = declared(
        0.0,
        unit="kg/m^3",
        example='"870 kg/m^3"',
        description="rho, density of the liquid",
        minimum=0.0,
        strict=True,
        needed_by=HYDRAULIC_ONLY,
        allowed_by=HYDRAULIC_ONLY,
    )
    tank_pressure: float = declared(
        0.0,
        unit="Pa",
        example='"0 kPa"',
        description="return line pressure (gauge)",
        minimum=0.0,
        needed_by=HYDRAULIC_ONLY,
        allowed_by=HYDRAULIC_ONLY,
    )
    air_fraction: float = declared(
        0.0,
        unit="",
        example="0.005",
        description="X0, entrained air by volume at atmospheric pressure",
        minimum=0.0,
        allowed_by=HYDRAULIC_ONLY,
    )


ORIFICE_VALVES = ("orifice", "servo")


@dataclass(frozen=True)
class ValveParameters:
    """The valve. ``max_area`` is the effective flow area at ``max_command``; the compiled
    mirror carries the area per volt, ``area_gain = max_area / max_command`` [m^2/V]."""

    COMPILED_DERIVED = ("area_gain", "lag_rate")

    model: ValveModel = declared(
        unit=None, example='"orifice"', description="valve model", selector=True, needed_by=ALL
    )
    max_command: float = declared(
        unit="V",
        example='"10 V"',
        description="u_max, the command is clipped to +-u_max",
        minimum=0.0,
        strict=True,
        needed_by=ALL,
    )
    flow_gain: float = declared(
        0.0,
        unit="kg/(s*V)",
        example='"0.25 g/(s*V)"',
        description="Psi, mass flow per volt [seed 6.23]",
        minimum=0.0,
        strict=True,
        needed_by=("linear",),
        allowed_by=("linear",),
    )
    limit_band: float = declared(
        0.0,
        unit="Pa",
        example='"10 kPa"',
        description="band over which the linear valve's flow fades at supply and exhaust [reconstructed]",
        minimum=0.0,
        strict=True,
        needed_by=("linear",),
        allowed_by=("linear",),
    )
    max_area: float = declared(
        0.0,
        unit="m^2",
        example='"5 mm^2"',
        description="effective flow area at max_command",
        minimum=0.0,
        strict=True,
        needed_by=ORIFICE_VALVES,
        allowed_by=ORIFICE_VALVES,
    )
    discharge_coefficient: float = declared(
        0.0,
        unit="",
        example="0.61",
        description="C_D (servo) or Cf (orifice)",
        minimum=0.0,
        maximum=1.0,
        strict=True,
        needed_by=ORIFICE_VALVES,
        allowed_by=ORIFICE_VALVES,
    )
    laminar_pressure_drop: float = declared(
        0.0,
        unit="Pa",
        example='"50 kPa"',
        description="below it the servo valve's flow is linear in dP",
        minimum=0.0,
        strict=True,
        needed_by=("servo",),
        allowed_by=("servo",),
    )
    bandwidth: float = declared(
        0.0,
        unit="Hz",
        example='"100 Hz"',
        description="corner frequency of the valve's first-order lag; 0: it follows the command at once "
        "[reconstructed]",
        minimum=0.0,
    )
    flow_asymmetry: float = declared(
        0.0,
        unit="",
        example="0.1",
        description="fill/vent asymmetry a: filling flow x (1 + a), venting x (1 - a); 0: symmetric "
        "[reconstructed stand effect]",
        minimum=-0.9,
        maximum=0.9,
    )
    supply_droop: float = declared(
        0.0,
        unit="",
        example="0.05",
        description="share of the supply pressure lost at full filling opening, in proportion to the "
        "opening; 0: a stiff supply [reconstructed stand effect]",
        minimum=0.0,
        maximum=0.5,
    )
    critical_pressure_ratio: float = declared(
        0.0,
        unit="",
        example="0.3",
        description="the orifice valve's critical pressure ratio b (ISO 6358); 0: the ideal nozzle's "
        "0.528 with the Saint-Venant law [reconstructed stand effect]",
        minimum=0.0,
        maximum=0.528,
        allowed_by=("orifice",),
    )

    @property
    def area_gain(self) -> float:
        """Effective area per volt [m^2/V]."""
        return self.max_area / self.max_command

    @property
    def lag_rate(self) -> float:
        """``2 pi f`` [1/s] of the valve's lag (0: no lag)."""
        return 2.0 * math.pi * self.bandwidth


@dataclass(frozen=True)
class LoadParameters:
    """What the muscle moves and pulls against. The scripted external tension (positive
    stretches the muscle) is linear between its points and held outside them."""

    COMPILED_DERIVED = ("gravity_force",)

    moving_mass: float = declared(
        unit="kg",
        example='"0.5 kg"',
        description="M, the moving mass",
        minimum=0.0,
        strict=True,
        needed_by=ALL,
    )
    damping: float = declared(
        unit="N*s/m",
        example='"20 N*s/m"',
        description="c, viscous damping of the load",
        minimum=0.0,
        needed_by=ALL,
    )
    mounting: Mounting = declared(
        Mounting.HORIZONTAL,
        unit=None,
        example='"horizontal"',
        description="which way gravity acts on the mass",
        needed_by=ALL,
    )
    environment_stiffness: float = declared(
        0.0,
        unit="N/m",
        example='"0.876 N/mm"',
        description="k_env, environment spring on the load cell",
        minimum=0.0,
    )
    environment_rest_contraction: float = declared(
        0.0, unit="m", example='"0 mm"', description="x_env, contraction at which the spring is relaxed"
    )
    disturbance_times: tuple[float, ...] = declared(
        (), unit="s", example='["0 s", "1 s"]', description="times of the scripted tension's points"
    )
    disturbance_tensions: tuple[float, ...] = declared(
        (), unit="N", example='["0 N", "20 N"]', description="the scripted tension at those times"
    )
    guide_friction: float = declared(
        0.0,
        unit="N",
        example='"5 N"',
        description="F_c, kinetic (Coulomb) friction of the stand's guide and seals on the moving mass; 0: none "
        "[reconstructed stand effect, famsim.muscle.friction.guide_friction_force]",
        minimum=0.0,
    )
    guide_breakaway: float = declared(
        0.0,
        unit="N",
        example='"7 N"',
        description="F_s, the guide's breakaway (static) friction; at most F_c: no Stribeck dip",
        minimum=0.0,
    )
    stribeck_velocity: float = declared(
        0.0,
        unit="m/s",
        example='"2 mm/s"',
        description="v_S, the speed over which the guide's friction falls from F_s to F_c (needed with a "
        "breakaway above F_c)",
        minimum=0.0,
    )
    stick_velocity: float = declared(
        0.0,
        unit="m/s",
        example='"0.5 mm/s"',
        description="v_e, the tanh smoothing of the guide friction's sign: below it the mass creeps (needed "
        "with guide_friction; RK4 needs F_s dt / (M v_e) below about 2.8)",
        minimum=0.0,
    )

    def __post_init__(self) -> None:
        from famsim.config import (
            ConfigError,
        )  # a ValueError the CLI reports in one line (no import cycle here)

        if self.guide_friction > 0.0 and self.stick_velocity <= 0.0:
            raise ConfigError(
                f"load.stick_velocity must be positive with a guide friction (guide_friction "
                f'{self.guide_friction} N); give it, e.g. "0.5 mm/s"'
            )
        if self.guide_breakaway > self.guide_friction > 0.0 and self.stribeck_velocity <= 0.0:
            raise ConfigError(
                f"load.stribeck_velocity must be positive with a breakaway above the guide friction "
                f'({self.guide_breakaway} N > {self.guide_friction} N); give it, e.g. "2 mm/s"'
            )

    @property
    def gravity_force(self) -> float:
        """External force along ``-x`` from gravity [N]: ``M g`` hanging, ``-M g`` standing."""
        sign = {Mounting.HORIZONTAL: 0.0, Mounting.HANGING: 1.0, Mounting.STANDING: -1.0}[self.mounting]
        return sign * self.moving_mass * STANDARD_GRAVITY


pad_to(LoadParameters, "disturbance_times", MAX_DISTURBANCE_POINTS)
pad_to(LoadParameters, "disturbance_tensions", MAX_DISTURBANCE_POINTS)


@dataclass(frozen=True)
class MullinsParameters:
    """Ogden-Roxburgh softening of the tube (:mod:`famsim.muscle.mullins`); ``r = 0`` means none."""

    r: float = declared(
        0.0,
        unit="",
        example="2.0",
        description="Ogden-Roxburgh r (> 1); 0 turns the effect off",
        minimum=1.0,
        strict=True,
        needed_by=ALL,
    )
    m: float = declared(
        0.0,
        unit="Pa",
        example='"20 kPa"',
        description="Ogden-Roxburgh m (an energy density)",
        minimum=0.0,
        strict=True,
        needed_by=ALL,
    )
    beta: float = declared(0.0, unit="", example="0.1", description="Ogden-Roxburgh beta", minimum=0.0)
    prior_contraction: float = declared(
        0.0,
        unit="m",
        example='"30 mm"',
        description="largest contraction the tube was loaded to before",
        minimum=0.0,
    )

    @property
    def enabled(self) -> bool:
        return self.r > 0.0

    @property
    def ratio(self) -> float:
        """``r`` under its older name."""
        return self.r

    @property
    def energy(self) -> float:
        """``m`` under its older name."""
        return self.m


@dataclass(frozen=True)
class EndParameters:
    """End effects and non-ideal geometry (:mod:`famsim.muscle.end_effects`), in the
    ``[geometry]`` table. Chou & Hannaford's wall uses the tube's ``wall_thickness``."""

    model: EndModel = declared(
        EndModel.NONE,
        unit=None,
        example='"chou-hannaford"',
        key="end_model",
        table="geometry",
        description="end effects and non-ideal geometry (default none: Gaylord's cylinder)",
    )
    factor: float = declared(
        1.0,
        unit="",
        example="1.2",
        key="end_factor",
        table="geometry",
        minimum=1.0,
        description="Tondu & Lopez's correction factor k (>= 1; the tondu-lopez end model)",
    )
    deficit: float = declared(
        0.0,
        unit="",
        example="0.5",
        key="end_deficit",
        table="geometry",
        minimum=0.0,
        description="a, the end region's force deficit at L0 as a fraction of pi D0^2/4 (the end-region end "
        "model, reconstructed)",
    )
    decay: float = declared(
        0.03,
        unit="",
        example="0.03",
        key="end_decay",
        table="geometry",
        minimum=0.0,
        strict=True,
        description="lambda, the contraction (a fraction of L0) over which the end region's deficit fades "
        "by 1/e (the end-region end model)",
    )


@dataclass(frozen=True)
class PlantParameters:
    """Everything one actuator on its stand needs, in SI units."""

    name: str
    description: str
    geometry: BraidGeometry
    dead_volume: float = declared(
        unit="m^3",
        example='"5 cm^3"',
        description="V_d, volume of fittings and hoses",
        minimum=0.0,
        needed_by=ALL,
        table="geometry",
    )
    tube: TubeParameters = None  # type: ignore[assignment]
    friction: FrictionParameters = FrictionParameters()
    braid: BraidParameters = BraidParameters()
    fluid: FluidParameters = None  # type: ignore[assignment]
    valve: ValveParameters = None  # type: ignore[assignment]
    load: LoadParameters = None  # type: ignore[assignment]
    mullins: MullinsParameters = MullinsParameters()
    ends: EndParameters = EndParameters()
    contraction_stop: float = declared(
        0.0,
        unit="m",
        example='"50 mm"',
        minimum=0.0,
        table="geometry",
        description="an end stop: the contraction cannot exceed it (a muscle's rated stroke, e.g. 25 % of L0 for "
        "Festo's); 0: none",
    )

    def compiled(self):  # noqa: ANN201 - the generated NamedTuple type
        """The compiled mirror the model functions read (:func:`famsim.fields.compile_tree`),
        built once per parameter set (the tree is immutable)."""
        mirror = self.__dict__.get("_compiled")
        if mirror is None:
            mirror = compile_tree(self)
            object.__setattr__(self, "_compiled", mirror)
        return mirror

    def replace(self, **changes: object) -> PlantParameters:
        """A copy with top-level fields replaced (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain JSON-able dictionary (enums as their lower-case names), with the derived
        ``valve.area_gain``, ``mullins.ratio`` and ``mullins.energy`` that ``famsim show``
        has always printed."""

        def convert(value: object) -> object:
            if isinstance(value, IntEnum):
                return value.name.lower().replace("_", "-")
            if dataclasses.is_dataclass(value):
                return {f.name: convert(getattr(value, f.name)) for f in dataclasses.fields(value)}
            if isinstance(value, tuple):
                return [convert(v) for v in value]
            if isinstance(value, float) and not math.isfinite(value):
                return None
            return value

        document = convert(self)
        document["valve"]["area_gain"] = convert(self.valve.area_gain)  # type: ignore[index]
        document["mullins"]["ratio"] = self.mullins.r  # type: ignore[index]
        document["mullins"]["energy"] = self.mullins.m  # type: ignore[index]
        return document  # type: ignore[return-value]


TABLES: dict[type, str] = {
    BraidGeometry: "geometry",
    TubeParameters: "tube",
    FrictionParameters: "friction",
    BraidParameters: "braid",
    FluidParameters: "fluid",
    ValveParameters: "valve",
    LoadParameters: "load",
    MullinsParameters: "mullins",
    EndParameters: "geometry",
}
"""The TOML table of each parameter class of a preset."""


def without_disturbance(plant: PlantParameters) -> PlantParameters:
    """``plant`` with no scripted tension: what a controller's model knows of its load."""
    if not plant.load.disturbance_times:
        return plant
    return plant.replace(load=dataclasses.replace(plant.load, disturbance_times=(), disturbance_tensions=()))


def compiled(plant: PlantParameters | object):  # noqa: ANN201 - the compiled mirror
    """The compiled mirror of ``plant``: built from a :class:`PlantParameters`, or ``plant``
    itself when it is one already (what the model functions take)."""
    return plant.compiled() if isinstance(plant, PlantParameters) else plant
