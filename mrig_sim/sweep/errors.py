"""Errors of ``mrig-sim sweep`` (the CLI prints them as one line and exits 2)."""

from __future__ import annotations


class SweepError(ValueError):
    """A sweep cannot run (bad output directory, resume mismatch, incomplete results)."""


class SweepSpecError(SweepError):
    """The SPEC is invalid; the message names the key or parameter and what is allowed."""
