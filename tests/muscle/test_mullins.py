"""Mullins softening (Ogden-Roxburgh): first loading and later cycles differ; presets and runs use it.

Contract (famsim.muscle.mullins): ``eta = 1`` on the virgin curve (at or beyond the prior
maximum), ``1 - 1/r <= eta < 1`` below it, growing back to 1 as the stretch approaches the
maximum; no [mullins] table means no softening, bit for bit.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources

import numpy as np
import pytest
from relaxed_braid import D0, L0, B, N

from famsim.config import ConfigError, parse_plant
from famsim.data import QuasiStaticData
from famsim.identify import quasi_static_contractions
from famsim.muscle.mullins import ogden_roxburgh_factor, softening_factor
from famsim.params import MullinsParameters
from famsim.plant import tube_force
from famsim.quasistatic import max_stroke
from famsim.rigs import slider
from famsim.simulate import simulate_open_loop

C1, C2 = 2.5e5, 2.5e4


def factor(contraction: float, prior: float, ratio: float = 2.0, m: float = 5e4, beta: float = 0.1) -> float:
    return softening_factor(contraction, prior, L0 - contraction, B, N, L0, D0, C1, C2, ratio, m, beta)


def test_virgin_loading_is_not_softened_and_reloading_is() -> None:
    assert factor(0.02, 0.0) == 1.0  # beyond the prior maximum: the virgin curve
    assert factor(0.02, 0.02) == 1.0
    below = [factor(x, 0.03) for x in (0.0, 0.01, 0.02, 0.029)]
    assert all(1.0 - 1.0 / 2.0 <= value < 1.0 for value in below)
    assert all(a < b for a, b in zip(below, below[1:]))  # recovers towards the maximum


def test_ogden_roxburgh_factor_matches_its_formula() -> None:
    r, m, beta, energy, peak = 3.0, 2e3, 0.2, 1e3, 6e3
    expected = 1.0 - math.erf((peak - energy) / (m + beta * peak)) / r
    assert ogden_roxburgh_factor(energy, peak, r, m, beta) == pytest.approx(expected, rel=1e-15)
    assert ogden_roxburgh_factor(0.0, 1e9, r, m, beta) == pytest.approx(1.0 - 1.0 / r)


def preset_document(name: str = "pam-23mm-full") -> dict:
    return tomllib.loads((resources.files("famsim") / "presets" / f"{name}.toml").read_text(encoding="utf-8"))


def with_mullins(table: dict, name: str = "pam-23mm-full"):  # noqa: ANN201
    document = preset_document(name)
    document["mullins"] = table
    return parse_plant(document)


def test_presets_without_a_mullins_table_are_unchanged() -> None:
    plain = parse_plant(preset_document())
    assert not plain.mullins.enabled
    mirror = plain.compiled()
    assert mirror.mullins.r == 0.0 and mirror.mullins.prior_contraction == 0.0
    # a virgin tube (prior 0) is softened nowhere with x >= 0: the same curve
    virgin = with_mullins({"r": 2.0, "m": "5 kPa", "beta": 0.1})
    rated = plain.fluid.rated_pressure
    assert max_stroke(virgin.compiled(), rated) == max_stroke(mirror, rated)


def test_a_preconditioned_tube_contracts_further_in_a_simulation() -> None:
    plain = parse_plant(preset_document())
    worn = with_mullins({"r": 2.0, "m": "5 kPa", "beta": 0.1, "prior_contraction": "34 mm"})
    assert worn.mullins == MullinsParameters(2.0, 5e3, 0.1, 0.034)
    x, P = 0.02, 3e5
    length, braid = L0 - x, worn.geometry.braid_length
    assert tube_force(x, P, length, braid, worn.compiled()) < tube_force(
        x, P, length, braid, plain.compiled()
    )
    command = np.full(300, 4.0)  # fill part way, 0.3 s
    runs = [
        simulate_open_loop(p.compiled(), slider.initial_state(), command, 1e-3, 1e-4) for p in (plain, worn)
    ]
    assert all(r.ok for r in runs)
    assert runs[1].contraction[-1] > runs[0].contraction[-1] + 1e-4


def test_quasi_static_cycles_track_the_largest_contraction() -> None:
    virgin = with_mullins({"r": 2.0, "m": "5 kPa", "beta": 0.1})
    rated = virgin.fluid.rated_pressure
    up = np.linspace(0.0, rated, 11)
    cycle = np.concatenate([up, up[::-1][1:]])
    pressure = np.concatenate([cycle, cycle])
    rising = np.concatenate([np.arange(cycle.size) < 11] * 2)
    test = QuasiStaticData("cycles", pressure, np.zeros_like(pressure), np.zeros_like(pressure), rising)
    x = quasi_static_contractions(virgin, [test])
    first_up, first_down, second_up = x[:11], x[10:21][::-1], x[21:32]
    # first loading is the stiff virgin curve; unloading and the second loading are softer
    assert np.all(first_down[1:-1] > first_up[1:-1] + 1e-4)
    np.testing.assert_allclose(second_up, first_down, atol=1e-12)  # same pressures, same softening
    assert x[10] == pytest.approx(x[31], abs=1e-12)  # both reach the virgin curve's top


@pytest.mark.parametrize(
    "table, message",
    [
        ({"r": 1.0, "m": "5 kPa"}, r"`mullins.r` \(1.0\) must be greater than 1"),
        ({"m": "5 kPa"}, r"`mullins.r` is missing"),
        ({"r": 2.0, "m": "5 mm"}, r"`mullins.m`: '5 mm' is not a pressure"),
        (
            {"r": 2.0, "m": "5 kPa", "prior_contraction": "80 mm"},
            r"`mullins.prior_contraction` .* contraction limit",
        ),
        ({"r": 2.0, "m": "5 kPa", "ratio": 2}, r"`mullins.ratio` is not a known key"),
    ],
)
def test_bad_mullins_tables_are_named(table: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        with_mullins(table)


def test_mullins_needs_a_rubber_tube() -> None:
    with pytest.raises(ConfigError, match=r"softens a Mooney-Rivlin tube"):
        with_mullins({"r": 2.0, "m": "5 kPa"}, "pam-23mm-linear")
