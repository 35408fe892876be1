"""The 23 mm PAM's relaxed braid, shared by the muscle tests."""

import math

L0, D0 = 0.15, 0.023  # m
THETA0 = math.radians(25.0)
B = L0 / math.cos(THETA0)  # m, fibre length
N = B * math.sin(THETA0) / (math.pi * D0)  # turns
WALL = 1.6e-3  # m, tube wall
