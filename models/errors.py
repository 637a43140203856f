"""Exceptions raised by the model package for bad user input (the CLI exits 2 on these)."""

from __future__ import annotations

from sightline.core.errors import ConfigError, DataError, SightlineError


class ModelsError(SightlineError):
    """Base class for model-side input errors: bad training options, datasets or model folders."""


class ArtifactError(ModelsError):
    """A trained-model folder is missing a file or holds a wrong one; the message names the file."""


class DataTableError(ModelsError, DataError):
    """A data folder, ``runs.parquet`` / ``frames.parquet`` or one of their columns is missing or bad."""


class TrainConfigError(ModelsError, ConfigError):
    """A training option (config key, ``--set`` override, model name) is unknown or has a wrong type."""
