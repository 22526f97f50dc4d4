"""Errors raised by the control laws."""


class ControlSingularityError(ArithmeticError):
    """A control law was asked to invert its decoupling matrix where it is singular."""
