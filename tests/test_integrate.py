"""Runge-Kutta methods: convergence order against the matrix exponential, and on the plant."""

import numpy as np
import pytest
from scipy.linalg import expm

from famsim._jit import njit
from famsim.config import load_plant
from famsim.integrate import METHODS, make_stepper, method, work_array
from famsim.quasistatic import equilibrium_contraction
from famsim.rigs import slider
from famsim.simulate import simulate_open_loop


def linearized_plant():
    """Jacobian of the linear-model 23 mm PAM's rhs at rest at 300 kPa with the valve shut."""
    plant = load_plant("pam-23mm-linear")
    p = plant.compiled()
    pressure = 3e5
    z0 = slider.initial_state(equilibrium_contraction(p, pressure, external_tension=0.0), 0.0, pressure)
    scale = np.array([1e-3, 1e-2, 1e3])
    jacobian = np.empty((3, 3))
    for j in range(3):
        h = 1e-6 * scale[j]
        dz = np.zeros(slider.STATE_COUNT)
        dz[j] = h
        # the (x, xd, P) block: the valve is shut (u = v = 0, no lag in this preset)
        jacobian[:, j] = (slider.rhs(0.0, z0 + dz, 0.0, p)[:3] - slider.rhs(0.0, z0 - dz, 0.0, p)[:3]) / (
            2 * h
        )
    return jacobian, scale


@njit
def linear_rhs(time, z, command, p, out):
    for i in range(3):
        total = 0.0
        for j in range(3):
            total += p[3 * i + j] * z[j]
        out[i] = total


STEP = make_stepper(linear_rhs)


def integrate_linear(matrix, z0, duration, steps, tableau):
    dt = duration / steps
    work = work_array(tableau, 3)
    z, out = z0.copy(), np.empty(3)
    flat = matrix.ravel().copy()
    for k in range(steps):
        STEP(k * dt, z, 0.0, flat, dt, tableau.a, tableau.b, tableau.c, work, out)
        z[:] = out
    return z


@pytest.mark.parametrize("name", list(METHODS))
def test_order_against_matrix_exponential_of_linearized_plant(name):
    """Errors at h, h/2, h/4 against expm(A t) fall by 2^order (the linearized PAM's fast mode
    is ~ 370 rad/s; the steps keep h*omega between 0.04 and 0.01)."""
    matrix, scale = linearized_plant()
    # integrate in scaled variables so the error norm weighs the states alike
    scaled = matrix * scale[None, :] / scale[:, None]
    z0 = np.array([1.0, 0.0, 1.0])
    duration = 0.02
    exact = expm(scaled * duration) @ z0
    tableau = method(name)
    errors = [
        np.linalg.norm(integrate_linear(scaled, z0, duration, steps, tableau) - exact)
        for steps in (200, 400, 800)
    ]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert orders == pytest.approx([tableau.order] * 2, abs=0.15)


def test_rk4_converges_at_fourth_order_on_the_nonlinear_plant():
    """Self-convergence of the full-model PAM under a constant command (smooth: no stop contact)."""
    p = load_plant("pam-23mm-full").compiled()
    z0 = slider.initial_state(0.0, 0.0, 2e5)
    commands = np.full(40, 2.0)

    def final(dt):
        return simulate_open_loop(p, z0, commands, 1e-3, dt).states[-1, :3]

    reference = final(1e-3 / 64)
    scale = np.array([1e-3, 1e-2, 1e3])
    errors = [np.linalg.norm((final(1e-3 / n) - reference) / scale) for n in (2, 4, 8)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert orders == pytest.approx([4.0, 4.0], abs=0.3)


def test_unknown_method_names_the_choices():
    with pytest.raises(ValueError, match="rk4"):
        method("rk5")
