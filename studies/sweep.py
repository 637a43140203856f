"""Expand a study's sweep into cells: networks x grid points x zip rows, in a fixed order.

A cell's id is stable (index, network, swept values), so ``--resume`` finds its folder again; every
cell uses the study seed and run ids ``0 .. runs-1``, so cells are paired run by run (same
trajectories wherever the sweep does not touch ``scenario``/``sim``).
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from typing import Any

from sightline.core.config import with_values
from sightline.core.outputs import NAME_PATTERN
from sightline.studies.schema import CellConfig, StudySpec


@dataclass(frozen=True)
class Cell:
    """One point of the sweep on one network."""

    index: int
    id: str
    network: str
    values: dict[str, Any] = field(default_factory=dict)
    config: CellConfig = field(default_factory=CellConfig)


def _slug(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value)
    return re.sub(r"[^A-Za-z0-9.]+", "_", text).strip("_")[:24] or "x"


def network_key(network: str) -> str:
    """The network as it may appear in a folder name: a shipped name as it is, a folder path as a slug
    plus a hash of the path (two folders never share a key, and no key is a path)."""
    if NAME_PATTERN.match(network):
        return network
    slug = _slug(network).lstrip("._-") or "net"
    return f"{slug}_{hashlib.sha256(network.encode()).hexdigest()[:8]}"


def cell_id(index: int, network: str, values: dict[str, Any]) -> str:
    """``c003_cross4_setback_m-0.3_penetration-0.5``: index, network, last key part and value."""
    parts = [f"c{index:03d}", _slug(network)]
    parts += [f"{key.split('.')[-1]}-{_slug(v)}" for key, v in values.items()]
    return "_".join(parts)


def sweep_points(study: StudySpec) -> list[dict[str, Any]]:
    """The sweep's value dicts (grid product, then zip rows); ``[{}]`` when nothing is swept."""
    return study.sweep.points()


def expand_cells(study: StudySpec) -> list[Cell]:
    """All cells of a validated study, networks outermost."""
    cells: list[Cell] = []
    base = study.base_cell_dict()
    for network in study.networks:
        for values in sweep_points(study):
            config = CellConfig.model_validate(with_values(base, values))
            index = len(cells)
            cells.append(Cell(index, cell_id(index, network, values), network, values, config))
    return cells


def base_config(study: StudySpec) -> CellConfig:
    """The unswept cell config (what per-network training uses)."""
    return CellConfig.model_validate(study.base_cell_dict())
