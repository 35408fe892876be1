"""Control laws for artificial muscles: sliding mode (SMC, qSMC, PISMC, HAM SMC), impedance
(LIC, SMIC) and PID on the slider, and joint-angle SMC and PID with co-contraction on the
antagonistic joint, as explicit-state sampled controllers [MODEL.md 6; docs/joint.md]."""

from famsim.control.controller import LAWS, Controller, Gains, LawSpec, Measurement, check_gains
from famsim.control.joint import JOINT_LAWS, JointController, JointGains

__all__ = [
    "JOINT_LAWS",
    "LAWS",
    "Controller",
    "Gains",
    "JointController",
    "JointGains",
    "LawSpec",
    "Measurement",
    "check_gains",
]
