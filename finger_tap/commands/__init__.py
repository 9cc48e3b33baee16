"""Subcommands of the ``finger-tap`` CLI, one module each (see :mod:`finger_tap.cli`)."""
