"""ROS-free numerical core: parameters, Thelen 2003 muscles, finger dynamics, excitations, simulation."""

from finger_tap.model.excitation import (
    CoefficientError,
    Excitation,
    linear_to_paper,
    load_coefficients,
    paper_to_linear,
    save_coefficients,
)
from finger_tap.model.parameters import ParameterError, Parameters, defaults, load_parameters
from finger_tap.model.simulation import BatchSimulator, TimeGrid, Trajectory, initial_state, simulate

__all__ = [
    "BatchSimulator", "CoefficientError", "Excitation", "ParameterError", "Parameters", "TimeGrid",
    "Trajectory", "defaults", "initial_state", "linear_to_paper", "load_coefficients", "load_parameters",
    "paper_to_linear", "save_coefficients", "simulate",
]
