"""User-input errors shared by every package.

:class:`SightlineError` and its subclasses mean "bad input the user can fix": the CLI prints
``error: <message>`` (one line naming the field or file) and exits with code 2. Anything else is a bug
and keeps its traceback. Each package derives its own errors from these (``cosim.errors``,
``sensors.errors``, ``models.errors``), so one ``except SightlineError`` covers them all.
"""

from __future__ import annotations


class SightlineError(Exception):
    """Base class: bad input the user can fix (config, network, data folder, CLI argument)."""


class ConfigError(SightlineError):
    """A config file, ``--set`` override or study file is invalid; the message names the field."""


class DataError(SightlineError):
    """A data folder or table (runs/frames/scores parquet, ``meta.json``) is missing or malformed."""
