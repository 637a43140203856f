"""Exceptions raised by the sensor layer for bad user input (the CLI exits 2 on these)."""

from __future__ import annotations


class SensorsError(Exception):
    """Base class for sensor-layer input errors (bad config values, bad geometry)."""
