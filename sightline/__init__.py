"""Sightline: collision-risk studies on the SUMO traffic simulator.

The public API (see README, "Python API")::

    import sightline

    study = sightline.Study.load("quickstart")        # a shipped study, or a path to a YAML file
    results = study.run("out/quickstart")             # simulate, train, score, evaluate, report
    results.summary                                   # pandas frames: runs, frames, outcomes, ...

Importing ``sightline`` is light (no torch, libsumo or matplotlib): the names below load on first use.
The subpackages are ``sightline.core``, ``sightline.cosim``, ``sightline.sensors``,
``sightline.models`` and ``sightline.studies``; the shipped networks are the package resource
``sightline.sumo_nets``. The one thing importing ``sightline`` sets is ``NUMBA_CACHE_DIR``'s default,
where the user has not set it (:mod:`sightline.core.kernel_cache`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

import sightline.core.kernel_cache  # noqa: F401  (NUMBA_CACHE_DIR's default, before numba is imported)

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    "Study": "sightline.studies.api",
    "CellConfig": "sightline.studies.schema",
    "SimulateConfig": "sightline.cosim.config",
    "SimulationResult": "sightline.cosim.api",
    "StudyResults": "sightline.studies.api",
    "load_results": "sightline.studies.api",
    "simulate": "sightline.cosim.api",
    "SightlineError": "sightline.core.errors",
    "ConfigError": "sightline.core.errors",
    "DataError": "sightline.core.errors",
}

__all__ = [
    "CellConfig",
    "ConfigError",
    "DataError",
    "SightlineError",
    "SimulateConfig",
    "SimulationResult",
    "Study",
    "StudyResults",
    "__version__",
    "load_results",
    "simulate",
]

if TYPE_CHECKING:
    from sightline.core.errors import ConfigError, DataError, SightlineError
    from sightline.cosim.api import SimulationResult, simulate
    from sightline.cosim.config import SimulateConfig
    from sightline.studies.api import Study, StudyResults, load_results
    from sightline.studies.schema import CellConfig


def __getattr__(name: str) -> Any:
    """Load an exported name on first use (PEP 562), so ``import sightline`` stays light."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(
            f"module 'sightline' has no attribute {name!r}; public names: {', '.join(__all__)}"
        )
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
