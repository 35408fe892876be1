"""The supply line and the valve's two paths as a real stand has them [reconstructed stand effects].

Two flow-side effects of a real stand that the valve laws of :mod:`famsim.fluid.pneumatic` and
:mod:`famsim.fluid.hydraulic` leave out, each off at its default of 0 (the ideal stand's numbers
are then unchanged bit for bit):

- **Supply droop with flow.** A compressor's receiver or a hydraulic power unit behind a
  regulator and a line delivers less than its set pressure while flow is drawn: the regulator's
  droop and the line's loss grow with the flow. Reconstructed as a drop in proportion to the
  valve's filling opening ``|u| / u_max`` (the flow at a given pressure drop is in proportion to
  the opening): ``P_s' = P_s (1 - droop |u| / u_max)``. Regulator datasheets quote a droop of a
  few percent of the set pressure over their flow range (``droop = 0.05`` at full opening is
  typical); the seed gives nothing about its supply.
- **Fill/vent asymmetry.** A proportional valve's P->A and A->R paths are different orifices;
  datasheets quote their nominal flows separately, commonly within 10-20 % of each other. The
  flow per volt is scaled by ``1 + a`` when filling and ``1 - a`` when venting.
"""

from __future__ import annotations

from famsim._jit import njit


@njit
def drooped_supply(supply_pressure: float, droop: float, opening: float) -> float:
    """The supply pressure [Pa] the valve sees at a filling ``opening`` ``|u|/u_max`` (0-1)
    when the supply loses the share ``droop`` of ``supply_pressure`` [Pa] at full opening."""
    if droop == 0.0:
        return supply_pressure
    return supply_pressure * (1.0 - droop * min(max(opening, 0.0), 1.0))


@njit
def asymmetry_factor(side: float, asymmetry: float) -> float:
    """The flow factor of one side of the valve: ``1 + a`` filling (``side > 0``), ``1 - a``
    venting."""
    if side > 0.0:
        return 1.0 + asymmetry
    return 1.0 - asymmetry
