"""Errors of the parameter layer."""

from __future__ import annotations


class ParameterError(ValueError):
    """A parameter value, name or file is invalid; the message names the parameter and range."""
