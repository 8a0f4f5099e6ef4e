"""The error of bad input, shared by every module of the core (``parameters`` re-exports it)."""


class ParameterError(ValueError):
    """Invalid input. The message names the parameter and its allowed range."""
