"""Camera projection, eqs. (2)-(3), FOV and the wall line-of-sight frame (analytic answers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.sensors.camera import Camera, eq2_distance, eq3_bearing, project_box
from sightline.sensors.config import CameraConfig, LidarConfig, SensorsConfig, V2VConfig
from sightline.sensors.geometry import Footprints, box_corners
from sightline.sensors.pipeline import SensorPipeline
from sightline.sensors.snapshot import Snapshot
from tests.oracles import box_points_3d

L, W, H = QCAR_LENGTH_M, QCAR_WIDTH_M, QCAR_HEIGHT_M


def _detect(cfg: CameraConfig, tx: float, ty: float, th: float = 0.0) -> bool:
    cam = Camera(cfg)
    det = cam.observe(
        (0.0, 0.0, 0.0),
        box_points_3d(tx, ty, th, L, W, H),
        box_corners(tx, ty, th, L, W)[0],
        np.zeros((0, 2, 2)),
        np.random.default_rng(0),
        False,
    )
    return det.detected


@pytest.mark.parametrize("dist", [1.0, 2.5, 6.0])
def test_eq2_round_trips_with_projected_bbox_height(dist: float) -> None:
    cfg = CameraConfig(forward_m=0.0, height_m=H / 2)
    bbox = project_box(cfg, (0.0, 0.0, 0.0), box_points_3d(dist, 0.0, 0.0, L, W, H))
    assert bbox is not None
    near_face = dist - L / 2
    assert bbox[3] - bbox[1] == pytest.approx(cfg.fy_px * H / near_face)
    assert eq2_distance(cfg.fy_px, H, bbox[3] - bbox[1]) == pytest.approx(near_face)
    assert eq3_bearing(cfg.fx_px, cfg.cx_px, 0.5 * (bbox[0] + bbox[2])) == pytest.approx(0.0, abs=1e-12)


def test_eq3_bearing_positive_right() -> None:
    cfg = CameraConfig(forward_m=0.0)
    bbox = project_box(cfg, (0.0, 0.0, 0.0), box_points_3d(4.0, -1.0, 0.0, L, W, H))
    assert bbox is not None
    assert eq3_bearing(cfg.fx_px, cfg.cx_px, 0.5 * (bbox[0] + bbox[2])) > 0


def test_distortion_is_applied() -> None:
    pts = box_points_3d(2.0, 0.5, 0.0, L, W, H)
    plain = project_box(CameraConfig(), (0.0, 0.0, 0.0), pts)
    bent = project_box(CameraConfig(distortion=(0.3, 0.0, 0.0, 0.0, 0.0)), (0.0, 0.0, 0.0), pts)
    assert plain is not None and bent is not None
    assert abs(bent[2] - plain[2]) > 1.0


def test_outside_fov_or_range_is_not_detected() -> None:
    cfg = CameraConfig()
    assert _detect(cfg, 4.0, 0.0)
    assert not _detect(cfg, 4.0, 4.0)
    assert not _detect(cfg, -4.0, 0.0)
    assert not _detect(cfg, 0.0, 3.0)
    assert not _detect(cfg, cfg.max_range_m + 1.0, 0.0)


def test_behind_camera_partly_is_clipped_not_garbage() -> None:
    bbox = project_box(CameraConfig(forward_m=0.0), (0.0, 0.0, 0.0), box_points_3d(0.1, 0.0, 0.0, L, W, H))
    assert bbox is not None
    assert bbox[0] >= 0 and bbox[2] <= 640 and bbox[1] >= 0 and bbox[3] <= 480


def _wall_run(y0: float, speed: float, n_frames: int) -> tuple[list[bool], list[bool], float]:
    """Stationary ego at the origin facing east, a thin wall x in [3, 3.1], y in [-5, 1], and a target
    driving north along x = 6 from y0. Returns per frame (camera detected, LiDAR sees target)."""
    sensors = SensorsConfig(
        noise=False,
        cameras=(CameraConfig(forward_m=0.0, min_visible_fraction=1.0),),
        lidar=LidarConfig(),
    )
    fp = Footprints.from_polygons([[(3.0, -5.0), (3.1, -5.0), (3.1, 1.0), (3.0, 1.0)]])
    pipe = SensorPipeline(
        sensors,
        V2VConfig(penetration=0.0),
        fp,
        ["ego", "tgt"],
        np.random.default_rng(0),
        np.random.default_rng(1),
    )
    dt = 1.0 / 7.4
    cam, lid = [], []
    for f in range(n_frames):
        t = f * dt
        snap = Snapshot.build(
            t,
            ["ego", "tgt"],
            [0.0, 6.0],
            [0.0, y0 + speed * t],
            [0.0, math.pi / 2],
            [0.0, speed],
            [L, L],
            [W, W],
            [H, H],
        )
        rows = pipe.on_frame(snap, f)
        row = next(r for r in rows if r["ego_id"] == "ego")
        cam.append(bool(row["cam_detected"]))
        lid.append(bool((pipe.last_scans["ego"].owner == 1).any()))
    return cam, lid, dt


def test_wall_blocks_then_first_visible_frame_is_analytic() -> None:
    y0, speed = 0.0, 0.5
    cam, lid, dt = _wall_run(y0, speed, 60)
    assert not cam[0] and not lid[0]
    # camera (all facing samples must be seen): the rear-right corner (6.096, y - L/2) must clear the
    # wall corner (3, 1), i.e. (y - L/2) / 6.096 > 1 / 3.
    y_cam = 6.0 + W / 2
    y_cam = y_cam / 3.0 + L / 2
    f_cam = math.floor((y_cam - y0) / (speed * dt)) + 1
    assert cam.index(True) == f_cam
    # LiDAR: the first ray above atan(1/3) must reach the front-left corner (5.904, y + L/2).
    res = LidarConfig().angular_resolution_rad
    a_star = (math.floor(math.atan(1.0 / 3.0) / res) + 1) * res
    y_lid = (6.0 - W / 2) * math.tan(a_star) - L / 2
    f_lid = math.ceil((y_lid - y0) / (speed * dt))
    assert lid.index(True) == f_lid
