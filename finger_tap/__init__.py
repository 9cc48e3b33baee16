"""finger_tap: musculoskeletal simulation and optimal control of rapid index-finger tapping."""

__version__ = "0.1.0"
