"""Errors of the sensor stage (rate input and readout)."""

from __future__ import annotations


class SensorError(Exception):
    """Base class of the sensor stage's errors."""


class ProfileError(SensorError, ValueError):
    """A rate profile SPEC or file is invalid (the message says what and where)."""
