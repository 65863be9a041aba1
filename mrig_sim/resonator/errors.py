"""Errors of the resonator stage."""

from __future__ import annotations

from mrig_sim.params.errors import ParameterError


class ResonatorError(Exception):
    """Base class of the resonator stage's errors."""


class EigenSolveError(ResonatorError):
    """The eigenproblem did not converge to the requested mode branch."""


__all__ = ["EigenSolveError", "ParameterError", "ResonatorError"]
