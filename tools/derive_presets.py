"""Derive the stroke-setting constants of the built-in presets and write the TOML files.

The seed names its actuators (PAMs of 23 mm and 39.4 mm diameter, HAM prototypes A12 and
A15) but not their dimensions. The geometry, materials and valves below are representative
choices (reasons in each preset's description and in README.md). One constant per preset
is then solved for so that the free contraction at the rated pressure matches the seed's
stroke: the linear stiffness ``k`` for the linear variants, ``C3`` for the full ones
(``C1``, ``C2`` are typical of the rubbers named). Run: python tools/derive_presets.py
"""

from __future__ import annotations

import sys
from pathlib import Path

from scipy.optimize import brentq

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from famsim.config import load_plant  # noqa: E402
from famsim.quasistatic import max_stroke  # noqa: E402

PRESETS = ROOT / "src" / "famsim" / "presets"

ACTUATORS = {
    "pam-23mm": dict(
        target="34 mm",
        fluid="pneumatic",
        length="150 mm",
        diameter="23 mm",
        angle="25 deg",
        dead="10 cm^3",
        mass="0.5 kg",
        damping="30 N*s/m",
        supply="620 kPa",
        c1="0.25 MPa",
        c2="0.025 MPa",
        wall="1.6 mm",
        flow_gain="0.21 g/(s*V)",
        max_area="1.5 mm^2",
        fibers=48,
        fiber_area="0.5 mm^2",
        fiber_modulus="10 GPa",
        friction="1.0 s/m",
        contact_points=48,
        contact_area="1 mm^2",
        about="23 mm bore PAM (the seed's smaller PAM). Latex-like tube, PET braid, 6.2 bar shop air.",
    ),
    "pam-39mm": dict(
        target="34 mm",
        fluid="pneumatic",
        length="170 mm",
        diameter="39.4 mm",
        angle="25 deg",
        dead="15 cm^3",
        mass="0.8 kg",
        damping="50 N*s/m",
        supply="620 kPa",
        c1="0.25 MPa",
        c2="0.025 MPa",
        wall="2.0 mm",
        flow_gain="0.6 g/(s*V)",
        max_area="4.5 mm^2",
        fibers=72,
        fiber_area="0.5 mm^2",
        fiber_modulus="10 GPa",
        friction="1.0 s/m",
        contact_points=72,
        contact_area="1 mm^2",
        about="39.4 mm bore PAM (the seed's larger PAM). Latex-like tube, PET braid, 6.2 bar shop air.",
    ),
    "ham-a12": dict(
        target="32.3 mm",
        fluid="hydraulic",
        length="190 mm",
        diameter="12.7 mm",
        angle="25 deg",
        dead="20 cm^3",
        mass="2 kg",
        damping="200 N*s/m",
        supply="7 MPa",
        c1="1.0 MPa",
        c2="0.1 MPa",
        wall="3.0 mm",
        max_area="0.5 mm^2",
        fibers=48,
        fiber_area="0.25 mm^2",
        fiber_modulus="70 GPa",
        friction="0.5 s/m",
        contact_points=48,
        contact_area="1 mm^2",
        about="Half-inch HAM prototype A12: nitrile tube, aramid braid, 7 MPa supply.",
    ),
    "ham-a15": dict(
        target="32.3 mm",
        fluid="hydraulic",
        length="215 mm",
        diameter="15.9 mm",
        angle="25 deg",
        dead="20 cm^3",
        mass="2 kg",
        damping="200 N*s/m",
        supply="7 MPa",
        c1="1.0 MPa",
        c2="0.1 MPa",
        wall="3.2 mm",
        max_area="0.6 mm^2",
        fibers=48,
        fiber_area="0.3 mm^2",
        fiber_modulus="70 GPa",
        friction="0.5 s/m",
        contact_points=48,
        contact_area="1 mm^2",
        about="Five-eighths-inch HAM prototype A15: nitrile tube, aramid braid, 7 MPa supply.",
    ),
}


def render(name: str, a: dict, variant: str, constant: float) -> str:
    full = variant == "full"
    lines = [
        f"# famsim preset {name}-{variant}: written by tools/derive_presets.py, which solved for",
        f"# {'tube.c3' if full else 'tube.stiffness'} so that the free contraction at the rated pressure is {a['target']}.",
        "[preset]",
        f'name = "{name}-{variant}"',
        f'description = "{a["about"]} '
        + (
            "Full model: Mooney-Rivlin tube with C3, braid friction, stretching braid."
            if full
            else (
                "Linear model of seed 6.34-6.37: linear tube stiffness, braid friction."
                if a["fluid"] == "hydraulic"
                else "Linear model of seed 6.19-6.23: linear tube stiffness, isothermal air, linear valve."
            )
        )
        + '"',
        "",
        "[geometry]",
        f'relaxed_length = "{a["length"]}"',
        f'relaxed_diameter = "{a["diameter"]}"',
        f'braid_angle = "{a["angle"]}"',
        f'dead_volume = "{a["dead"]}"',
        "",
        "[load]",
        f'moving_mass = "{a["mass"]}"',
        f'damping = "{a["damping"]}"',
        'mounting = "horizontal"',
        "",
        "[tube]",
    ]
    if full:
        lines += [
            'model = "mooney-rivlin"',
            f'c1 = "{a["c1"]}"',
            f'c2 = "{a["c2"]}"',
            f"c3 = {constant:.6g}",
            f'wall_thickness = "{a["wall"]}"',
        ]
    else:
        lines += ['model = "linear"', f'stiffness = "{constant:.6g} N/m"']
    hydraulic = a["fluid"] == "hydraulic"
    if full or hydraulic:
        lines += [
            "",
            "[friction]",
            'model = "seed"',
            f'coefficient = "{a["friction"]}"',
            f"contact_points = {a['contact_points']}",
            f'contact_area = "{a["contact_area"]}"',
        ]
    if full:
        lines += [
            "",
            "[braid]",
            "deformation = true",
            f"fiber_count = {a['fibers']}",
            f'fiber_area = "{a["fiber_area"]}"',
            f'fiber_modulus = "{a["fiber_modulus"]}"',
        ]
    lines += [
        "",
        "[fluid]",
        f'kind = "{a["fluid"]}"',
        f'supply_pressure = "{a["supply"]}"',
        f'rated_pressure = "{a["supply"]}"',
        'atmospheric_pressure = "101.325 kPa"',
    ]
    if hydraulic:
        lines += [
            'bulk_modulus = "1.5 GPa"',
            "air_fraction = 0.005",
            'density = "870 kg/m^3"',
            'tank_pressure = "0 kPa"',
            "",
            "[valve]",
            'model = "servo"',
            'max_command = "10 V"',
            f'max_area = "{a["max_area"]}"',
            "discharge_coefficient = 0.61",
            'laminar_pressure_drop = "1 MPa"',
        ]
    elif full:
        lines += [
            "polytropic_index = 1.2",
            'temperature = "293.15 K"',
            "",
            "[valve]",
            'model = "orifice"',
            'max_command = "10 V"',
            f'max_area = "{a["max_area"]}"',
            "discharge_coefficient = 0.8",
        ]
    else:
        lines += [
            "polytropic_index = 1.0",
            'temperature = "293.15 K"',
            "",
            "[valve]",
            'model = "linear"',
            'max_command = "10 V"',
            f'flow_gain = "{a["flow_gain"]}"',
            'limit_band = "10 kPa"',
        ]
    return "\n".join(lines) + "\n"


def stroke_for(name: str, a: dict, variant: str, constant: float) -> float:
    path = PRESETS / f"{name}-{variant}.toml"
    path.write_text(render(name, a, variant, constant), encoding="utf-8")
    plant = load_plant(path)
    return max_stroke(plant.compiled(), plant.fluid.rated_pressure)


def main() -> None:
    PRESETS.mkdir(parents=True, exist_ok=True)
    from famsim.config import to_si

    for name, a in ACTUATORS.items():
        target = to_si(a["target"], "m", "target", "")
        for variant, bracket in (("linear", (1e2, 1e7)), ("full", (0.0, 50.0))):

            def miss(
                c: float, name: str = name, a: dict = a, variant: str = variant, target: float = target
            ) -> float:
                return stroke_for(name, a, variant, c) - target

            constant = brentq(miss, *bracket, xtol=1e-10)
            stroke = stroke_for(name, a, variant, constant)
            print(
                f"{name}-{variant}: {'c3' if variant == 'full' else 'k'} = {constant:.6g}, stroke {stroke * 1e3:.3f} mm"
            )


if __name__ == "__main__":
    main()
