"""famsim: model, simulate, identify and control fluidic artificial muscles.

The physics lives in small float functions that numba compiles (``geometry``, ``muscle``,
``fluid``), assembled into plants in :mod:`famsim.plant`; parameters are validated once,
at the boundary (:mod:`famsim.config`), and carried inside as SI floats.
"""

__version__ = "0.1.0"
