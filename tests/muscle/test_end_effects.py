import math

import pytest

from famsim.config import load_plant
from famsim.geometry import gaylord_area, volume
from famsim.muscle.end_effects import EndModel, corrected_area, corrected_volume
from famsim.plant import chamber_volume, muscle_force

L0, B, N, T, D0 = 0.2, 0.2 / math.cos(math.radians(24.0)), 2.3, 1e-3, 0.02


@pytest.mark.parametrize("model, factor", [(EndModel.TONDU_LOPEZ, 1.3), (EndModel.CHOU_HANNAFORD, 1.0)])
@pytest.mark.parametrize("length", [0.15, 0.19, 0.2, 0.205])
def test_area_is_minus_the_volume_derivative(model, factor, length):
    step = 1e-7
    derivative = (
        corrected_volume(model, length + step, B, N, L0, factor, T, D0, 0.0, 0.03)
        - corrected_volume(model, length - step, B, N, L0, factor, T, D0, 0.0, 0.03)
    ) / (2 * step)
    assert corrected_area(model, length, B, N, L0, factor, T, D0, 0.0, 0.03) == pytest.approx(
        -derivative, rel=1e-6
    )


def test_limits_are_gaylord():
    for length in (0.15, 0.2):
        gaylord = gaylord_area(length, B, N)
        assert corrected_area(
            int(EndModel.TONDU_LOPEZ), length, B, N, L0, 1.0, T, D0, 0.0, 0.03
        ) == pytest.approx(gaylord, rel=1e-12)
        assert corrected_area(
            int(EndModel.CHOU_HANNAFORD), length, B, N, L0, 1.0, 0.0, D0, 0.0, 0.03
        ) == pytest.approx(gaylord, rel=1e-12)
        assert corrected_volume(int(EndModel.NONE), length, B, N, L0, 1.0, T, D0, 0.0, 0.03) == volume(
            length, B, N
        )


def test_chou_hannaford_closed_form_at_relaxed_length():
    # Chou & Hannaford eq. 8 at theta0: pi P [D_b t (2 sin - 1/sin) - t^2] with D_b = b / (n pi)
    sine = math.sin(math.acos(L0 / B))
    expected = gaylord_area(L0, B, N) + math.pi * (B / (N * math.pi) * T * (2 * sine - 1 / sine) - T * T)
    assert corrected_area(int(EndModel.CHOU_HANNAFORD), L0, B, N, L0, 1.0, T, D0, 0.0, 0.03) == pytest.approx(
        expected, rel=1e-12
    )


def test_plant_force_and_volume_are_consistent_for_the_festo_preset():
    # the force's pressure part is P * dV/dx of the chamber the dynamics see
    p = load_plant("festo-dmsp-20").compiled()
    for x in (-0.005, 0.01, 0.04):
        area = (muscle_force(x, 0.0, 3e5, p) - muscle_force(x, 0.0, 0.0, p)) / 3e5
        step = 1e-7
        dv = (chamber_volume(x + step, 3e5, p)[0] - chamber_volume(x - step, 3e5, p)[0]) / (2 * step)
        assert chamber_volume(x, 3e5, p)[1] == pytest.approx(dv, rel=1e-6)
        # the tube's C3 term is the only other pressure-proportional force
        from famsim.muscle.stiffness import c3_constraint_force
        from famsim.plant import braid_state

        length, braid = braid_state(x, 3e5, p)
        c3 = c3_constraint_force(1.0, length, braid, p.geometry.turns, p.tube.wall_thickness, p.tube.c3)
        assert area == pytest.approx(dv - c3, rel=1e-6)


def test_end_model_off_keeps_the_vector():
    for name in ("pam-23mm-full", "ham-a12-linear"):
        p = load_plant(name).compiled()
        assert p.ends.model == 0 and p.ends.factor == 1.0


@pytest.mark.parametrize("length", [0.15, 0.19, 0.2, 0.206])
def test_the_end_region_area_is_minus_its_volume_derivative(length):
    model, deficit, decay, step = int(EndModel.END_REGION), 0.5, 0.03, 1e-7
    derivative = (
        corrected_volume(model, length + step, B, N, L0, 1.0, T, D0, deficit, decay)
        - corrected_volume(model, length - step, B, N, L0, 1.0, T, D0, deficit, decay)
    ) / (2 * step)
    assert corrected_area(model, length, B, N, L0, 1.0, T, D0, deficit, decay) == pytest.approx(
        -derivative, rel=1e-6
    )


def test_the_end_region_deficit_by_hand():
    # at L0 the deficit is a * pi D0^2 / 4; one decay length into the contraction it is 1/e of that;
    # the volume is Gaylord's at L0 and a A0 lambda L0 (1 - 1/e) short one decay length in
    model, deficit, decay = int(EndModel.END_REGION), 0.4, 0.025
    area0 = math.pi * D0 * D0 / 4
    assert corrected_area(model, L0, B, N, L0, 1.0, T, D0, deficit, decay) == pytest.approx(
        gaylord_area(L0, B, N) - deficit * area0, rel=1e-12
    )
    inside = L0 * (1 - decay)
    assert corrected_area(model, inside, B, N, L0, 1.0, T, D0, deficit, decay) == pytest.approx(
        gaylord_area(inside, B, N) - deficit * area0 / math.e, rel=1e-12
    )
    assert corrected_volume(model, L0, B, N, L0, 1.0, T, D0, deficit, decay) == pytest.approx(
        volume(L0, B, N)
    )
    assert corrected_volume(model, inside, B, N, L0, 1.0, T, D0, deficit, decay) == pytest.approx(
        volume(inside, B, N) - deficit * area0 * decay * L0 * (1 - 1 / math.e), rel=1e-12
    )
    # no deficit: Gaylord's cylinder
    assert corrected_area(model, inside, B, N, L0, 1.0, T, D0, 0.0, decay) == gaylord_area(inside, B, N)


def test_the_end_region_is_consistent_in_force_and_volume_in_the_plant():
    # the force's pressure part is P * dV/dx of the chamber the dynamics see, with the end region on
    from famsim.catalog import start_document
    from famsim.config import parse_plant

    document = start_document("festo-dmsp-20", "end-region")
    document["geometry"].update({"end_deficit": 0.5, "end_decay": 0.03})
    document["tube"]["c3"] = 0.0
    p = parse_plant(document, "end-region test").compiled()
    for x in (-0.006, 0.0, 0.01, 0.04):
        area = (muscle_force(x, 0.0, 3e5, p) - muscle_force(x, 0.0, 0.0, p)) / 3e5
        step = 1e-7
        dv = (chamber_volume(x + step, 3e5, p)[0] - chamber_volume(x - step, 3e5, p)[0]) / (2 * step)
        assert chamber_volume(x, 3e5, p)[1] == pytest.approx(dv, rel=1e-6)
        assert area == pytest.approx(dv, rel=1e-6)
