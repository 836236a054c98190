"""Exception classes, and the CLI exit code of each (DESIGN §9)."""

from __future__ import annotations


class FivebarError(Exception):
    """Base class of every error the toolbox raises on purpose."""

    exit_code = 1


class InputError(FivebarError, ValueError):
    """A value given by the user is not allowed; the message names it and what is."""

    exit_code = 2


class ComputationError(FivebarError):
    """A computation on valid input failed (non-finite state, singular configuration)."""

    exit_code = 1


class UnreachableConfigurationError(ComputationError):
    """The distal links cannot meet, or the target lies outside the workspace."""


class SingularConfigurationError(ComputationError):
    """The configuration is at, or too near, a type-1 or type-2 singularity."""
