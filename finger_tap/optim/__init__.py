"""Optimal control of the 30 Fourier coefficients and the paper's study (ROS-free)."""

from finger_tap.optim.objective import Cancelled
from finger_tap.optim.solve import Solution, SolveSettings, optimize

__all__ = ["Cancelled", "Solution", "SolveSettings", "optimize"]
