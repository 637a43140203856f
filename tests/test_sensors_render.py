"""Rendering: a frame has the expected content and every output format writes a readable file."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.sensors.config import CameraConfig, SensorsConfig
from sightline.sensors.errors import RenderError
from sightline.sensors.geometry import Footprints
from sightline.sensors.pipeline import scan_world
from sightline.sensors.render import LinkState, Overlay, View, draw_frame, write_frames
from sightline.sensors.snapshot import Snapshot


def _frame() -> np.ndarray:
    fp = Footprints.from_polygons([[(2.0, 1.0), (4.0, 1.0), (4.0, 3.0), (2.0, 3.0)]])
    snap = Snapshot.build(
        0.0,
        ["a", "b"],
        [0.0, 5.0],
        [0.0, 2.0],
        [0.0, math.pi],
        [1, 1],
        [QCAR_LENGTH_M] * 2,
        [QCAR_WIDTH_M] * 2,
        [QCAR_HEIGHT_M] * 2,
    )
    hits, _ = scan_world(SensorsConfig(), snap, "a", fp)
    view = View.fit(np.array([[-2.0, -2.0], [7.0, 4.0]]), width_px=320)
    lanes = [(np.array([[-2.0, 0.0], [7.0, 0.0]]), 0.4)]
    overlay = Overlay([CameraConfig()], "a", hits, [LinkState("a", "b", True, True)], "coop")
    return draw_frame(view, lanes, fp, snap, overlay)


def test_frame_shape_and_content() -> None:
    img = _frame()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[1] == 320
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 10


@pytest.mark.parametrize("suffix", [".png", ".gif", ".mp4"])
def test_write_formats(tmp_path: Path, suffix: str) -> None:
    frames = [_frame() for _ in range(3)]
    out = write_frames(tmp_path / f"x{suffix}", frames)
    assert out.exists() and out.stat().st_size > 0
    if suffix == ".png":
        assert cv2.imread(str(out)) is not None


def test_unknown_suffix(tmp_path: Path) -> None:
    with pytest.raises(RenderError, match=r"\.mp4"):
        write_frames(tmp_path / "x.avi", [_frame()])
