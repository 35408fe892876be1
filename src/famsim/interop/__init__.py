"""Bridges from famsim to the Python control ecosystem (optional extra ``famsim[interop]``).

- :mod:`famsim.interop.control`: rigs as python-control systems (``to_nlsys``), their
  equilibria and linearisations (``equilibrium``, ``linearize``, ``zero_order_hold``), and
  a python-control state-feedback design as famsim's ``statefeedback`` law
  (``state_feedback_gains``).
- :mod:`famsim.envs`: the rigs as Gymnasium environments (``famsim/Slider-v0``,
  ``famsim/Joint-v0``).

Nothing here is imported by famsim's core; without the extra, importing these modules
raises an ImportError that names it.
"""
