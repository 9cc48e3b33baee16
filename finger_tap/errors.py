"""The one exception family for bad user input (files, values, messages)."""


class InputError(ValueError):
    """User input is invalid; the message says which field and what is accepted."""
