"""The task, optimal control of the 30 Fourier coefficients, and the paper's study (ROS-free).

The names below load their module on first use (PEP 562): ``from finger_tap.optim.task import
Task`` (every node, ``simulate``) does not pay for the solver's imports (cma, scipy.stats: about
1.5 s of CPU at every start).
"""

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from finger_tap.optim.batch import BatchSimulator
    from finger_tap.optim.objective import Cancelled
    from finger_tap.optim.solve import Solution, SolveSettings, optimize
    from finger_tap.optim.task import Task, check_reachable, default_task, load_task

#: public name -> the module of finger_tap.optim that defines it
_HOMES = {"BatchSimulator": "batch", "Cancelled": "objective", "Solution": "solve", "SolveSettings": "solve",
          "optimize": "solve", "Task": "task", "check_reachable": "task", "default_task": "task", "load_task": "task"}

__all__ = ["BatchSimulator", "Cancelled", "Solution", "SolveSettings", "Task", "check_reachable", "default_task",
           "load_task", "optimize"]


def __getattr__(name: str) -> object:
    if name not in _HOMES:
        raise AttributeError(f"module 'finger_tap.optim' has no attribute {name!r}")
    return getattr(import_module(f"finger_tap.optim.{_HOMES[name]}"), name)
