"""The per-frame sensor models are functions of their inputs (ARCHITECTURE.md, "Packages"): they write
none of them, keep no state between calls and draw only from the Generator they are given."""

from __future__ import annotations

import dataclasses
import math
import pickle
from typing import Any

import numpy as np
import pytest

from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.sensors.association import associate, scan_candidates
from sightline.sensors.camera import CameraRig, box_points_from_footprint
from sightline.sensors.config import SensorsConfig
from sightline.sensors.geometry import Footprints
from sightline.sensors.lidar import cast_segmented, draw_noise, target_status
from sightline.sensors.pipeline import ego_pose, world_edges
from sightline.sensors.snapshot import Snapshot


def _frozen(arr: np.ndarray) -> np.ndarray:
    out = np.array(arr)
    out.setflags(write=False)
    return out


def _frame(cfg: SensorsConfig, snap: Snapshot, buildings: Footprints, seed: int) -> tuple[Any, ...]:
    """Ego 0's camera detection of target 1, its LiDAR scan, the candidates near the detection and the
    association: the pipeline's per-frame chain, with noise on, from read-only inputs."""
    rng = np.random.default_rng(seed)
    pose = ego_pose(snap, 0)
    edges, owner, corners = (_frozen(a) for a in world_edges(snap, buildings, 0, 10.0))
    rig = CameraRig(cfg.cameras)
    half_diag = 0.5 * math.hypot(QCAR_LENGTH_M, QCAR_WIDTH_M)
    pre = rig.precheck(pose, float(snap.x_m[1]), float(snap.y_m[1]), half_diag)
    box3d = _frozen(box_points_from_footprint(corners[1], float(snap.height_m[1])))
    n_b = len(edges) - 4
    det = rig.observe(pose, box3d, corners[1], _frozen(edges[owner != 1]), rng, True, pre, n_b)
    scan, seg = cast_segmented(cfg.lidar, pose, edges, owner, draw_noise(cfg.lidar, rng, True))
    near = [(det.d_m, det.theta_rad)]
    cands = scan_candidates(
        scan, seg, cfg.lidar, cfg.association, QCAR_LENGTH_M, QCAR_WIDTH_M, True, near, edges[:n_b]
    )
    status = target_status(cfg.lidar, pose, corners[1], 1, edges, owner, cfg.lidar.min_cluster_points)
    return det, scan, seg, cands, associate(near, cands, cfg.association), status


def test_per_frame_sensor_models_write_no_input_and_repeat_exactly() -> None:
    cfg = SensorsConfig()
    snap = Snapshot.build(
        1.0, ["ego", "tgt"], [0.0, 3.0], [0.0, 0.8], [0.0, -math.pi / 2], [1.0, 1.2],
        [QCAR_LENGTH_M] * 2, [QCAR_WIDTH_M] * 2, [QCAR_HEIGHT_M] * 2,
    )  # fmt: skip
    buildings = Footprints.from_polygons([[(1.0, 2.0), (3.0, 2.0), (3.0, 4.0), (1.0, 4.0)]])
    before = pickle.dumps((cfg, snap, buildings))
    first = _frame(cfg, snap, buildings, seed=7)
    det, _, _, cands, match, status = first
    assert det.detected and len(cands) >= 1 and match == [0] and status == "detected"  # the chain did work
    assert pickle.dumps(_frame(cfg, snap, buildings, seed=7)) == pickle.dumps(first)  # no state kept
    assert pickle.dumps((cfg, snap, buildings)) == before  # no input written
    assert pickle.dumps(_frame(cfg, snap, buildings, seed=8)) != pickle.dumps(first)  # noise: from rng only
    with pytest.raises(dataclasses.FrozenInstanceError):
        snap.time_s = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        snap.x_m[0] = 1.0
