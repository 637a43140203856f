"""Project exceptions for the co-simulation side. Each is a user-facing problem with a one-line message.

The CLI prints ``error: <message>`` and exits with code 2 for :class:`SightlineError` (and for the
sensor and model packages' own error bases); anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

from pydantic import ValidationError


class SightlineError(Exception):
    """Base class: bad input the user can fix (config, network, data folder, CLI argument)."""


class ConfigError(SightlineError):
    """A config file, ``--set`` override or study file is invalid; the message names the field."""


class NetworkError(SightlineError):
    """A network folder is unknown, incomplete or holds broken XML."""


class DataError(SightlineError):
    """A data folder or table (runs/frames/scores parquet) is missing or malformed."""


class SimulationError(Exception):
    """SUMO failed while simulating one run; recorded in the run's ``status`` (not a user error)."""


def format_validation_error(exc: ValidationError, source: str = "") -> str:
    """First pydantic error as ``[source: ]path.to.field: what was expected, got X``."""
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"]) or "(root)"
    got = err.get("input")
    got_text = "" if isinstance(got, dict) else f", got {got!r}"
    prefix = f"{source}: " if source else ""
    return f"{prefix}{loc}: {err['msg']}{got_text}"
