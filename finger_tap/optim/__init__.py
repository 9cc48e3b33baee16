"""The task, optimal control of the 30 Fourier coefficients, and the paper's study (ROS-free)."""

from finger_tap.optim.batch import BatchSimulator
from finger_tap.optim.objective import Cancelled
from finger_tap.optim.solve import Solution, SolveSettings, optimize
from finger_tap.optim.task import Task, check_reachable, default_task, load_task

__all__ = ["BatchSimulator", "Cancelled", "Solution", "SolveSettings", "Task", "check_reachable", "default_task",
           "load_task", "optimize"]
