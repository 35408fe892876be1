"""Control laws for artificial muscles: sliding mode (SMC, qSMC, PISMC, HAM SMC), impedance
(LIC, SMIC) and PID, as explicit-state sampled controllers [MODEL.md 6]."""

from famsim.control.controller import LAWS, Controller, Gains, LawSpec, Measurement, check_gains

__all__ = ["LAWS", "Controller", "Gains", "LawSpec", "Measurement", "check_gains"]
