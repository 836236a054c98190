"""Exception classes, and the CLI exit code of each (DESIGN §9)."""

from __future__ import annotations


class FivebarError(Exception):
    """Base class of every error the toolbox raises on purpose."""

    exit_code = 1


class InputError(FivebarError, ValueError):
    """A value given by the user is not allowed; the message names it and what is.

    The message is one line: a newline or control character that came from the user's
    input (a key in a file, a value) is shown escaped.
    """

    exit_code = 2

    def __init__(self, message: object = "", *args: object) -> None:
        if isinstance(message, str) and not message.isprintable():
            message = "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii")
                              for c in message)  # fmt: skip
        super().__init__(message, *args)


class ComputationError(FivebarError):
    """A computation on valid input failed (non-finite state, singular configuration)."""

    exit_code = 1


class UnreachableConfigurationError(ComputationError):
    """The distal links cannot meet, or the target lies outside the workspace."""


class SingularConfigurationError(ComputationError):
    """The configuration is at, or too near, a type-1 or type-2 singularity."""


class TrajectoryError(InputError):
    """The desired path leaves the workspace or comes near a singularity."""


class SimulationDivergedError(ComputationError):
    """A simulation produced non-finite values or left the workspace.

    Attributes
    ----------
    time : float
        First sample time (s) at which the run was no longer valid.
    state : list of float
        The plant state (theta, dtheta) there, or the last finite one.
    reason : str
        What went wrong.
    result : object
        The result over the valid part of the run (a ``SimulationResult``).
    """

    def __init__(self, message: str, time: float, state: list, reason: str, result: object) -> None:
        super().__init__(message)
        self.time, self.state, self.reason, self.result = time, state, reason, result


class TheoryWarning(UserWarning):
    """A parameter is computable but outside the assumptions of the paper's theorem."""


class ModelWarning(UserWarning):
    """The controllers' model is not what its settings say (e.g. a centre of mass that
    ``estimate_com_scale`` cannot scale)."""
