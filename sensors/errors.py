"""Exceptions raised by the sensor layer for bad user input (the CLI exits 2 on these)."""

from __future__ import annotations

from sightline.core.errors import SightlineError


class SensorsError(SightlineError):
    """Base class for sensor-layer input errors (bad config values, bad geometry)."""


class UnknownNameError(SensorsError):
    """A registry lookup (sensor, delivery curve, extrapolation, output format, ...) got an unknown name.

    The message lists the valid names.
    """


class GeometryError(SensorsError):
    """Input geometry is unusable: wrong array shape, vehicle id absent from a snapshot, empty lane list."""


class RenderError(SensorsError):
    """A frame sequence cannot be written (unknown suffix, no frames, writer failed to open) or a picture
    was asked for with options that do not go together."""
