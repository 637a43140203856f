"""Errors of the SUMO layer. User-input errors derive from :class:`core.errors.SightlineError` (the CLI
prints one line and exits 2); :class:`SimulationError` is recorded in a run's ``status`` instead."""

from __future__ import annotations

from sightline.core.errors import ConfigError, DataError, SightlineError

__all__ = ["ConfigError", "DataError", "NetworkError", "SightlineError", "SimulationError"]


class NetworkError(SightlineError):
    """A network folder is unknown, incomplete or holds broken XML."""


class SimulationError(Exception):
    """SUMO failed while simulating one run; recorded in the run's ``status`` (not a user error)."""
