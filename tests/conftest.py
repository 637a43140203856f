"""Shared pytest fixtures: small real-SUMO datasets built once per session."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from sightline.cosim.config import SimulateConfig
from sightline.cosim.networks import resolve_network
from sightline.cosim.runner import simulate


@pytest.fixture(scope="session")
def cross4_gt_200() -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """200 ground-truth-only cross4 runs (seed 7), shared by the sampler and label tests."""
    return simulate(resolve_network("cross4"), SimulateConfig(), 200, seed=7, workers=1, sensing=False)


@pytest.fixture()
def net_copy(tmp_path: Path) -> Path:
    """A private copy of the tjunction sources, for tests that break or rebuild a network."""
    import shutil

    src = resolve_network("tjunction").folder
    dst = tmp_path / "mynet"
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".build"))
    return dst
