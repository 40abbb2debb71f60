"""The errors of identification (the CLI maps both to exit 2, one line)."""

from __future__ import annotations

from heli_mj.errors import InputError


class IdentifyError(ValueError, InputError):
    """Bad identification input: a data file, a parameter name, a bound, an option."""


class NotIdentifiable(IdentifyError):
    """A parameter that the data cannot determine (a zero or dependent Jacobian column)."""
