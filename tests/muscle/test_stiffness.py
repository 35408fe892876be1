"""Tube stiffness: Mooney-Rivlin energy and force, the C3 term, linear (MODEL.md section 3)."""

import math

import numpy as np
import pytest
from relaxed_braid import D0, L0, WALL, B, N

from famsim.muscle.stiffness import c3_constraint_force, mooney_rivlin_energy, mooney_rivlin_force


def energy(length, c1=2.5e5, c2=2.5e4):
    return mooney_rivlin_energy(length, B, N, L0, D0, WALL, c1, c2)


@pytest.mark.parametrize("constants", [(2.5e5, 2.5e4), (3e5, 0.0), (0.0, 1e5)])
@pytest.mark.parametrize("length", [0.115, 0.125, 0.135, 0.145, 0.149])
def test_mooney_rivlin_force_is_energy_derivative(length, constants):
    """F_MR = -dU/dL, with dU/dL from a central difference of the stored energy."""
    c1, c2 = constants
    h = 1e-7
    numeric = -(energy(length + h, c1, c2) - energy(length - h, c1, c2)) / (2 * h)
    analytic = mooney_rivlin_force(length, B, N, L0, D0, WALL, c1, c2)
    assert analytic == pytest.approx(numeric, rel=1e-6, abs=1e-9)


def test_mooney_rivlin_is_unstressed_at_rest_and_resists_contraction():
    assert energy(L0) == pytest.approx(0.0, abs=1e-15)
    assert mooney_rivlin_force(L0, B, N, L0, D0, WALL, 2.5e5, 2.5e4) == pytest.approx(0.0, abs=1e-9)
    forces = [mooney_rivlin_force(L, B, N, L0, D0, WALL, 2.5e5, 2.5e4) for L in np.linspace(0.12, 0.1499, 10)]
    assert all(f > 0 for f in forces)
    assert all(a > b for a, b in zip(forces, forces[1:]))  # stiffer the more it contracts


def test_c3_force_is_hoop_section_times_pressure():
    """F_C3 = C3 P pi D t with the braid's diameter D = sqrt(b^2 - L^2) / (n pi) worked out
    here from the fibre length and turns (not famsim.geometry): C3 P t sqrt(b^2 - L^2) / n."""
    length, pressure, c3 = 0.13, 4e5, 2.5
    expected = c3 * pressure * WALL * math.sqrt(B**2 - length**2) / N
    assert c3_constraint_force(pressure, length, B, N, WALL, c3) == pytest.approx(expected, rel=1e-13)
    # at the relaxed length D = D0, so the force is C3 P pi D0 t
    assert c3_constraint_force(pressure, L0, B, N, WALL, c3) == pytest.approx(
        c3 * pressure * math.pi * D0 * WALL, rel=1e-12
    )
    assert c3_constraint_force(-pressure, length, B, N, WALL, c3) == pytest.approx(-expected, rel=1e-13)


@pytest.mark.parametrize("length", [0.115, 0.135, 0.149, 0.152, 0.156])
def test_yeoh_force_is_its_energy_derivative(length):
    """F_Y = -V_r dW_Y/dL with W_Y = C20 (I1 - 3)^2, on both sides of L0."""
    from famsim.muscle.stiffness import yeoh_energy_density, yeoh_force

    c20, h = 4e4, 1e-7
    rubber = math.pi * D0 * WALL * L0
    numeric = (
        -rubber
        * (
            yeoh_energy_density(length + h, B, N, L0, D0, c20)
            - yeoh_energy_density(length - h, B, N, L0, D0, c20)
        )
        / (2 * h)
    )
    assert yeoh_force(length, B, N, L0, D0, WALL, c20) == pytest.approx(numeric, rel=1e-6, abs=1e-9)


def test_yeoh_term_is_zero_at_rest_and_of_second_order_near_it():
    # I1 - 3 is quadratic in the strain (incompressible: its first order cancels) and dI1/dL linear,
    # so F_Y ~ strain^3: doubling a small strain multiplies it by 8, the closer the smaller the strain
    from famsim.muscle.stiffness import yeoh_force

    assert yeoh_force(L0, B, N, L0, D0, WALL, 4e4) == pytest.approx(0.0, abs=1e-12)

    def doubling(strain):
        return yeoh_force(L0 * (1 - 2 * strain), B, N, L0, D0, WALL, 4e4) / yeoh_force(
            L0 * (1 - strain), B, N, L0, D0, WALL, 4e4
        )

    assert abs(doubling(1e-4) - 8.0) < 0.2 * abs(doubling(1e-3) - 8.0)  # the rest is of first order
    assert doubling(1e-4) == pytest.approx(8.0, rel=5e-3)
