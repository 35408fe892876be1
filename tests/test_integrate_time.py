"""The generic stepper evaluates a time-dependent right-hand side at its stage times: on
y' = t^3 every method of order >= k integrates the polynomial exactly up to degree k - 1."""

import numpy as np
import pytest

from famsim._jit import njit
from famsim.integrate import METHODS, make_stepper, work_array


@njit
def _power_rhs(time, z, command, p, out):
    out[0] = 1.0  # y0' = 1
    out[1] = time  # y1' = t
    out[2] = time * time  # y2' = t^2
    out[3] = time * time * time  # y3' = t^3


@pytest.mark.parametrize("name", list(METHODS))
def test_a_step_of_a_time_polynomial_is_exact_to_the_methods_order(name):
    tableau = METHODS[name]
    step = make_stepper(_power_rhs)
    start, dt = 0.7, 0.3
    z = np.zeros(4)
    out = np.empty(4)
    step(start, z, 0.0, np.zeros(1), dt, tableau.a, tableau.b, tableau.c, work_array(tableau, 4), out)
    end = start + dt
    exact = [dt, (end**2 - start**2) / 2, (end**3 - start**3) / 3, (end**4 - start**4) / 4]
    for degree in range(tableau.order):  # a quadrature of order p is exact for t^k, k < p
        assert out[degree] == pytest.approx(exact[degree], rel=1e-13), (name, degree)
