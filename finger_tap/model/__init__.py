"""ROS-free numerical core: the plant, its state, Thelen 2003 muscles, finger dynamics, excitations, simulation.

Nothing here knows the task (what the finger is asked to do): that is :mod:`finger_tap.optim.task`.
"""

from finger_tap.model.excitation import (
    CoefficientError,
    Excitation,
    linear_to_paper,
    load_coefficients,
    paper_to_linear,
    save_coefficients,
)
from finger_tap.model.parameter_file import ParameterError
from finger_tap.model.plant import Plant, default_plant, load_plant
from finger_tap.model.simulation import Reference, TimeGrid, Trajectory, simulate
from finger_tap.model.state import State, static_start

__all__ = [
    "CoefficientError", "Excitation", "ParameterError", "Plant", "Reference", "State", "TimeGrid", "Trajectory",
    "default_plant", "linear_to_paper", "load_coefficients", "load_plant", "paper_to_linear", "save_coefficients",
    "simulate", "static_start",
]
