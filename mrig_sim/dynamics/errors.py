"""Errors of the dynamics stage."""

from __future__ import annotations


class DynamicsError(Exception):
    """Base class of the dynamics stage's errors."""


class NonFiniteInputError(DynamicsError, ValueError):
    """A rate, step or state that is NaN or infinite was passed in."""
