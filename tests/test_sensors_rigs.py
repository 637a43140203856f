"""Camera rigs (issue 10): the fisheye lens, the presets, why a target is not seen (``cam_status``,
``lidar_status``) on hand-built scenes with analytic answers, and noise-free features that equal the
ground truth for every rig.

The scenes put the target's one camera-facing side square to the sight line, so its
``samples_per_face`` = 5 sample points sit at known lateral offsets (-W/2, -W/4, 0, W/4, W/2); what
the camera sees of them then follows from plane geometry: a bearing against the half field of view, a
sight line against a wall's end point.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.core.tables import CAM_STATUSES, LIDAR_STATUSES, PIPELINE_ROW_KEYS
from sightline.sensors.camera import (
    Camera,
    CameraRig,
    bbox_features,
    box_points_from_footprint,
    project_box,
    project_points,
)
from sightline.sensors.config import RIGS, CameraConfig, SensorsConfig, V2VConfig, camera_preset, rig_cameras
from sightline.sensors.ego_camera import FisheyeRigChain, rig_is_fisheye
from sightline.sensors.geometry import Footprints, box_corners, mount_pose_world
from sightline.sensors.pipeline import SensorPipeline, world_edges
from sightline.sensors.snapshot import Snapshot
from tests.oracles import box_edges, box_points_3d

L, W, H = QCAR_LENGTH_M, QCAR_WIDTH_M, QCAR_HEIGHT_M
SAMPLE_OFFSETS_M = (-W / 2, -W / 4, 0.0, W / 4, W / 2)
"""Lateral offsets of the 5 sample points on a facing side of width W (``samples_per_face`` 5)."""
D_TOL_M, THETA_TOL_RAD, PSI_TOL_RAD, V_TOL_FRAC = 0.03, math.radians(1.0), math.radians(5.0), 0.05
"""The issue's noise-free tolerances: 3 cm, 1 deg, 5 deg, 5 %."""


def _cam_xy(cfg: CameraConfig) -> tuple[float, float]:
    x, y, _ = mount_pose_world(0.0, 0.0, 0.0, cfg.forward_m, cfg.lateral_m, cfg.yaw_rad)
    return x, y


def _target_at(cfg: CameraConfig, range_m: float, bearing_rad: float) -> tuple[float, float, float]:
    """Pose of a target whose near short side faces the camera squarely, its centre at ``range_m`` +
    L/2 along the world bearing ``bearing_rad`` (positive to the right) from the camera (ego at the
    origin facing +x): only that side faces the camera."""
    cx, cy = _cam_xy(cfg)
    d = range_m + L / 2
    heading = -bearing_rad
    return cx + d * math.cos(heading), cy + d * math.sin(heading), heading


def _observe(
    cfg: CameraConfig, pose: tuple[float, float, float], occluders: np.ndarray, n_b: int | None = None
) -> str:
    x, y, h = pose
    det = Camera(cfg).observe(
        (0.0, 0.0, 0.0),
        box_points_3d(x, y, h, L, W, H),
        box_corners(x, y, h, L, W)[0],
        occluders,
        np.random.default_rng(0),
        False,
        n_building_edges=n_b,
    )
    assert det.status in CAM_STATUSES
    assert det.detected == (det.status == "detected")
    return det.status


NO_EDGES = np.zeros((0, 2, 2))


# ---------------------------------------------------------------- the lens


def test_fisheye_preset_is_equidistant_160_deg() -> None:
    """qcar_csi_front: image radius f * theta (ideal equidistant lens), the image border at 80 deg."""
    cfg = camera_preset("qcar_csi_front")
    assert cfg.lens == "fisheye"
    left, right = cfg.fov_half_angles_rad
    assert left == pytest.approx(math.radians(80.0)) and right == pytest.approx(math.radians(80.0))
    for theta in (0.1, 0.6, 1.2, math.radians(79.0)):
        pt = np.array([[math.sin(theta), 0.0, math.cos(theta)]])  # camera frame: x right, z forward
        u, v = project_points(cfg, pt)[0]
        assert u - cfg.cx_px == pytest.approx(cfg.fx_px * theta, rel=1e-9) and v == pytest.approx(cfg.cy_px)


@pytest.mark.parametrize("preset", ["d435_rgb", "qcar_csi_front"])
@pytest.mark.parametrize(("range_m", "bearing_deg"), [(1.5, 0.0), (3.0, 20.0), (2.0, -25.0)])
def test_eqs_2_3_on_the_undistorted_box(preset: str, range_m: float, bearing_deg: float) -> None:
    """Eqs. (2)-(3) on the exact (noise-free) box give the near face: its distance within 2 cm plus
    W/2 sin(bearing) (the box's height is that of its nearest vertical edge, a face corner that much
    nearer in depth) and the centre's bearing within a degree, through either lens."""
    cfg = camera_preset(preset)
    bearing = math.radians(bearing_deg)
    pose = _target_at(cfg, range_m, bearing)
    bbox = project_box(cfg, (0.0, 0.0, 0.0), box_points_3d(*pose, L, W, H))
    assert bbox is not None
    d, th = bbox_features(cfg, bbox)
    cx, cy = _cam_xy(cfg)
    near = (cx + range_m * math.cos(-bearing), cy + range_m * math.sin(-bearing))
    assert d == pytest.approx(math.hypot(*near), abs=0.02 + W / 2 * abs(math.sin(bearing)))
    assert th == pytest.approx(math.atan2(-pose[1], pose[0]), abs=math.radians(1.0))


@pytest.mark.parametrize("distortion", [(0.0, 0.0, 0.0, 0.0), (0.02, -0.01, 0.003, -0.001)])
def test_fisheye_box_kernel_is_opencvs_projection(distortion: tuple[float, ...]) -> None:
    """The compiled fisheye bounding box equals the box of ``cv2.fisheye.projectPoints``'s pixels."""
    from sightline.sensors import kernels

    cfg = camera_preset("qcar_csi_front", distortion=distortion)
    pts = np.random.default_rng(3).uniform((-2.0, -0.5, 0.05), (2.0, 0.5, 3.0), (40, 3))
    uv = project_points(cfg, pts)
    got = kernels.fisheye_bbox(pts, cfg.fx_px, cfg.fy_px, cfg.cx_px, cfg.cy_px, np.array(distortion))
    np.testing.assert_allclose(got, (*uv.min(axis=0), *uv.max(axis=0)), rtol=0, atol=1e-9)


@pytest.mark.parametrize("distortion", [(0.0, 0.0, 0.0, 0.0), (0.02, -0.01, 0.003, -0.001)])
def test_fisheye_undistortion_is_opencvs(distortion: tuple[float, ...]) -> None:
    """The compiled undistortion equals ``cv2.fisheye.undistortPoints(..., P=K)`` and inverts the
    projection (points up to 75 deg off axis)."""
    from sightline.sensors.camera import undistort_pixels

    cfg = camera_preset("qcar_csi_front", distortion=distortion)
    ang = np.random.default_rng(4).uniform(-1.3, 1.3, (30, 2))
    pts = np.column_stack([np.tan(ang[:, 0]), 0.3 * np.tan(ang[:, 1]), np.ones(30)])
    uv = project_points(cfg, pts)
    k_mat = np.array([[cfg.fx_px, 0, cfg.cx_px], [0, cfg.fy_px, cfg.cy_px], [0, 0, 1.0]])
    ref = cv2.fisheye.undistortPoints(uv.reshape(-1, 1, 2), k_mat, np.array(distortion), P=k_mat).reshape(
        -1, 2
    )
    got = undistort_pixels(cfg, uv)
    np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-6)
    pinhole = pts[:, :2] / pts[:, 2:] * (cfg.fx_px, cfg.fy_px) + (cfg.cx_px, cfg.cy_px)
    np.testing.assert_allclose(got, pinhole, rtol=1e-9, atol=1e-7)


def test_fisheye_distortion_is_opencvs() -> None:
    plain = camera_preset("qcar_csi_front")
    bent = camera_preset("qcar_csi_front", distortion=(0.02, 0.0, 0.0, 0.0))
    pt = np.array([[math.sin(1.0), 0.0, math.cos(1.0)]])
    assert project_points(bent, pt)[0, 0] > project_points(plain, pt)[0, 0]
    ref, _ = cv2.fisheye.projectPoints(
        pt.reshape(1, 1, 3),
        np.zeros((1, 1, 3)),
        np.zeros((1, 1, 3)),
        np.array([[bent.fx_px, 0, bent.cx_px], [0, bent.fy_px, bent.cy_px], [0, 0, 1]]),
        np.array(bent.distortion),
    )
    assert project_points(bent, pt)[0] == pytest.approx(ref.reshape(2))


# ---------------------------------------------------------------- why not seen


@pytest.mark.parametrize("preset", ["d435_rgb", "qcar_csi_front"])
def test_target_at_the_fov_edge(preset: str) -> None:
    """Target at 3 m with its centre sample half a degree inside / outside the right FOV edge: 3 of 5
    samples in view (detected, min_visible_fraction 0.5) / 2 of 5 (out_of_fov). A sample's angle from
    the centre one is atan(offset / 3 m): 0.92 and 1.83 deg."""
    cfg = camera_preset(preset)
    edge = cfg.fov_half_angles_rad[1]
    assert math.degrees(math.atan(W / 4 / 3.0)) > 0.5
    assert _observe(cfg, _target_at(cfg, 3.0, edge - math.radians(0.5)), NO_EDGES) == "detected"
    assert _observe(cfg, _target_at(cfg, 3.0, edge + math.radians(0.5)), NO_EDGES) == "out_of_fov"
    assert _observe(cfg, _target_at(cfg, 3.0, edge + math.radians(10.0)), NO_EDGES) == "out_of_fov"


@pytest.mark.parametrize("preset", ["d435_rgb", "qcar_csi_front"])
def test_target_at_the_range_limit(preset: str) -> None:
    cfg = camera_preset(preset)
    r = cfg.max_range_m
    assert _observe(cfg, _target_at(cfg, r - 0.01, 0.0), NO_EDGES) == "detected"
    assert _observe(cfg, _target_at(cfg, r + 0.01, 0.0), NO_EDGES) == "out_of_range"
    assert _observe(cfg, _target_at(cfg, r + 0.01, 2.5), NO_EDGES) == "out_of_range"  # behind, far


def _wall_edges(x_m: float, y_top_m: float) -> np.ndarray:
    """A thin wall along x = ``x_m`` from y = -10 m up to ``y_top_m`` (its 4 edges)."""
    return box_edges(np.array([[[x_m, -10.0], [x_m + 0.05, -10.0], [x_m + 0.05, y_top_m], [x_m, y_top_m]]]))


@pytest.mark.parametrize("preset", ["d435_rgb", "qcar_csi_front"])
def test_target_behind_a_building_corner(preset: str) -> None:
    """Target straight ahead at 4 m, a wall at x = 2 whose end cuts the sight lines: the sight line to
    the sample at lateral offset y crosses x = 2 at y * (2 - cx) / (4 - cx); a wall end between the
    2nd and 3rd sample leaves 3 of 5 seen (detected), between the 3rd and 4th 2 of 5
    (occluded_building)."""
    cfg = camera_preset(preset)
    cx, _ = _cam_xy(cfg)
    pose = _target_at(cfg, 4.0 - cx, 0.0)
    ratio = (2.0 - cx) / (4.0 - cx)
    assert _observe(cfg, pose, _wall_edges(2.0, -0.03 * ratio)) == "detected"
    assert _observe(cfg, pose, _wall_edges(2.0, 0.03 * ratio)) == "occluded_building"
    # the same wall as another vehicle's outline (no building edges): occluded by a vehicle
    assert _observe(cfg, pose, _wall_edges(2.0, 0.03 * ratio), n_b=0) == "occluded_vehicle"
    # a building leaving enough in view and a vehicle hiding the rest: occluded_vehicle
    both = np.concatenate([_wall_edges(2.0, -0.03 * ratio), _wall_edges(3.0, 0.2)])
    assert _observe(cfg, pose, both, n_b=4) == "occluded_vehicle"


def test_rig_merges_to_one_detection_and_the_furthest_reason() -> None:
    """The 360 rig sees a target behind the ego (its back camera) where the front camera alone
    cannot; the rig reports the camera it came from; a far target is out_of_range for every camera."""
    front = CameraRig(rig_cameras("qcar_csi_front"))
    ring = CameraRig(rig_cameras("qcar_csi_360"))
    x, y, h = -2.0, 0.0, 0.0
    args = (
        box_points_3d(x, y, h, L, W, H),
        box_corners(x, y, h, L, W)[0],
        NO_EDGES,
        np.random.default_rng(0),
        False,
    )
    pre_f = front.precheck((0.0, 0.0, 0.0), x, y, 0.5 * math.hypot(L, W))
    assert all(pre_f)
    assert front.unseen((0.0, 0.0, 0.0), args[1], pre_f).status == "out_of_fov"
    pre = ring.precheck((0.0, 0.0, 0.0), x, y, 0.5 * math.hypot(L, W))
    det = ring.observe((0.0, 0.0, 0.0), *args, pre)
    assert det.detected and det.status == "detected"
    assert ring.cameras[det.camera].cfg.name == "qcar_csi_back"
    far = ring.precheck((0.0, 0.0, 0.0), 20.0, 0.0, 0.3)
    assert ring.unseen((0.0, 0.0, 0.0), None, far).status == "out_of_range"


# ---------------------------------------------------------------- through the pipeline


def _scene(
    sensors: SensorsConfig, fp: Footprints, poses: list[tuple[float, float, float]]
) -> list[dict[str, object]]:
    ids = [f"v{k}" for k in range(len(poses))]
    pipe = SensorPipeline(
        sensors, V2VConfig(penetration=0.0), fp, ids, np.random.default_rng(0), np.random.default_rng(1)
    )
    n = len(poses)
    snap = Snapshot.build(
        0.0,
        ids,
        [p[0] for p in poses],
        [p[1] for p in poses],
        [p[2] for p in poses],
        [0.0] * n,
        [L] * n,
        [W] * n,
        [H] * n,
    )
    rows = pipe.on_frame(snap, 0)
    assert all(list(r) == list(PIPELINE_ROW_KEYS) for r in rows)
    return [r for r in rows if r["ego_id"] == "v0"]


def test_pipeline_statuses_for_camera_and_lidar() -> None:
    """Ego v0 at the origin facing +x. v1 ahead at 3 m (seen by both); v2 behind a wall (LiDAR and
    camera blocked by a building); v3 20 m away (out of range for both)."""
    sensors = SensorsConfig(noise=False)
    wall = Footprints.from_polygons([[(1.0, 1.0), (1.2, 1.0), (1.2, 4.0), (1.0, 4.0)]])
    rows = _scene(sensors, wall, [(0.0, 0.0, 0.0), (3.0, 0.0, 0.0), (1.6, 3.0, 0.0), (20.0, 0.0, 0.0)])
    got = {r["target_id"]: (r["cam_status"], r["lidar_status"]) for r in rows}
    assert got["v1"] == ("detected", "detected")
    assert got["v2"] == ("occluded_building", "occluded_building")
    assert got["v3"] == ("out_of_range", "out_of_range")
    assert all(s in LIDAR_STATUSES for _, s in got.values())
    v1 = next(r for r in rows if r["target_id"] == "v1")
    assert v1["cam_index"] == 0
    assert next(r for r in rows if r["target_id"] == "v3")["cam_index"] == -1


def test_pipeline_vehicle_occlusion() -> None:
    """v1 straight ahead at 1.5 m hides v2 (ahead at 4 m, same line) from camera and LiDAR."""
    rows = _scene(
        SensorsConfig(noise=False), Footprints(), [(0.0, 0.0, 0.0), (1.5, 0.0, 0.0), (4.0, 0.0, 0.0)]
    )
    got = {r["target_id"]: (r["cam_status"], r["lidar_status"]) for r in rows}
    assert got["v1"] == ("detected", "detected")
    assert got["v2"] == ("occluded_vehicle", "occluded_vehicle")


BUILDING = Footprints.from_polygons([[(-4.0, -4.0), (-0.6, -4.0), (-0.6, -0.6), (-4.0, -0.6)]])


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_noise_off_features_equal_ground_truth_for_every_rig(rig: str) -> None:
    """A crossing behind a corner building (ego east along y = 0, target north along x = 0): with
    noise off every ``ego`` frame's features equal the ground truth within 3 cm / 1 deg / 5 deg / 5 %,
    and the rig does see the target onboard before the crossing."""
    sensors = SensorsConfig(noise=False, cameras=rig)
    pipe = SensorPipeline(
        sensors, V2VConfig(), BUILDING, ["ego", "tgt"], np.random.default_rng(0), np.random.default_rng(1)
    )
    dt, ego = 5.0 / 37.0, 0
    for f in range(int(6.5 / dt)):
        t = f * dt
        snap = Snapshot.build(
            t,
            ["ego", "tgt"],
            [-6.0 + t, 0.0],
            [0.0, -7.0 + 0.8 * t],
            [0.0, math.pi / 2],
            [1.0, 0.8],
            [L, L],
            [W, W],
            [H, H],
        )
        for r in pipe.on_frame(snap, f):
            if r["mode"] != "ego":
                continue
            ego += 1
            assert abs(float(r["d_m"]) - float(r["gt_d_m"])) < D_TOL_M, r  # type: ignore[arg-type]
            assert (
                abs(math.remainder(float(r["theta_rad"]) - float(r["gt_theta_rad"]), 2 * math.pi))
                < THETA_TOL_RAD
            )  # type: ignore[arg-type]
            gv = float(r["gt_v_mps"])  # type: ignore[arg-type]
            if math.isfinite(float(r["psi_rad"])) and gv > 0.3:  # type: ignore[arg-type]
                assert (
                    abs(math.remainder(float(r["psi_rad"]) - float(r["gt_psi_rad"]), 2 * math.pi))
                    < PSI_TOL_RAD
                ), r  # type: ignore[arg-type]
                assert abs(float(r["v_mps"]) - gv) / gv < V_TOL_FRAC, r  # type: ignore[arg-type]
    assert ego >= 5


def test_lidar_status_two_car_shortcut_equals_full_occluders() -> None:
    """In a two-car frame the pipeline hands the LiDAR status the building edges alone; with the full
    occluder list (buildings, then the target's outline, which is skipped) the status is the same."""
    from sightline.sensors.lidar import OWNER_BUILDING, target_status
    from sightline.sensors.pipeline import world_edges

    lid = SensorsConfig().lidar
    rng = np.random.default_rng(5)
    seen = set()
    for _ in range(200):
        tx, ty = rng.uniform(-8.0, 8.0, 2)
        snap = Snapshot.build(
            0.0,
            ["e", "t"],
            [0.0, tx],
            [0.0, ty],
            [0.3, rng.uniform(-3, 3)],
            [0.0, 0.0],
            [L, L],
            [W, W],
            [H, H],
        )
        edges, owner, corners = world_edges(snap, BUILDING, 0, 20.0)
        full = target_status(lid, (0.0, 0.0, 0.3), corners[1], 1, edges, owner, 3)
        b = BUILDING.edges
        short = target_status(lid, (0.0, 0.0, 0.3), corners[1], 1, b, np.full(len(b), OWNER_BUILDING), 3)
        assert full == short
        seen.add(full)
    assert {"detected", "occluded_building"} <= seen


@pytest.mark.parametrize(
    ("rig", "index", "distorted"),
    [("qcar_csi_360", 0, True), ("qcar_csi_360", 1, False), ("d435_rgb", 0, False)],
)
def test_camera_view_equals_visible_counts_then_project_box(rig: str, index: int, distorted: bool) -> None:
    """``Camera.view`` (one compiled call for a fisheye) against the two documented functions, bit for
    bit, on random targets around the ego (behind it, beside it, partly behind the camera, beyond
    range) with random walls and a building/vehicle edge split."""
    from sightline.sensors.camera import visible_counts

    cfg = rig_cameras(rig)[index]
    if distorted:
        cfg = cfg.model_copy(update={"distortion": (0.02, -0.01, 0.003, -0.001)})
    cam = Camera(cfg)
    rng = np.random.default_rng(21)
    seen = boxed = 0
    for _ in range(300):
        x, y, h = rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(-math.pi, math.pi)
        ego = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-3, 3)))
        walls = rng.uniform(-4, 4, (int(rng.integers(0, 5)), 2, 2))
        n_b = int(rng.integers(0, len(walls) + 1))
        box3d, corners = box_points_3d(x, y, h, L, W, H), box_corners(x, y, h, L, W)[0]
        counts, bbox = cam.view(ego, box3d, corners, walls, n_b)
        ref = visible_counts(cfg, ego, corners, walls, n_b)
        assert counts == ref
        ref_box = project_box(cfg, ego, box3d) if ref.total and ref.seen else None
        assert bbox == ref_box
        seen += ref.seen > 0
        boxed += bbox is not None
    assert seen > 15 and boxed > 10


@pytest.mark.parametrize("distortion", [(0.0, 0.0, 0.0, 0.0), (0.02, -0.01, 0.003, -0.001)])
def test_fisheye_column_is_undistort_pixels_bit_for_bit(distortion: tuple[float, ...]) -> None:
    """The three pixels ``bbox_features`` undistorts, in one compiled call, against
    ``undistort_pixels`` of the same pixels."""
    from sightline.sensors import kernels
    from sightline.sensors.camera import undistort_pixels

    cfg = camera_preset("qcar_csi_front", distortion=distortion)
    for u, v1, v2 in np.random.default_rng(5).uniform((0, 0, 0), (cfg.width_px, cfg.height_px, 50), (50, 3)):
        v2 = min(v1 + v2 + 1.0, float(cfg.height_px))
        vm = 0.5 * (v1 + v2)
        ref = undistort_pixels(cfg, np.array([[u, v1], [u, v2], [u, vm]]))
        got = kernels.fisheye_column(
            u, v1, v2, vm, cfg.fx_px, cfg.fy_px, cfg.cx_px, cfg.cy_px, np.array(distortion)
        )
        assert got == (ref[0, 1], ref[1, 1], ref[2, 0])


@pytest.mark.parametrize("rig", ["qcar_csi_front", "qcar_csi_360"])
@pytest.mark.parametrize("noise", [False, True])
def test_fisheye_rig_chain_equals_camera_rig(rig: str, noise: bool) -> None:
    """The pipeline's compiled rig (``sensors.ego_camera``) against ``CameraRig`` as the pipeline called
    it (precheck, then ``unseen`` or ``observe`` against buildings and the other vehicles): the same
    detections, statuses (of the same type) and draws, on random scenes of vehicles among buildings."""
    cams = rig_cameras(rig)
    assert rig_is_fisheye(cams) and not rig_is_fisheye(rig_cameras("d435_rgb"))
    chain, ref_rig = FisheyeRigChain(cams, noise), CameraRig(cams)
    fp = Footprints.from_polygons(
        [[(1.5, 1.0), (4.0, 1.0), (4.0, 3.0), (1.5, 3.0)], [(-4, -3), (-2, -3), (-2, -1)]]
    )
    rng = np.random.default_rng(8)
    statuses = set()
    for scene in range(60):
        n = int(rng.integers(2, 6))
        xy = rng.uniform(-4, 4, (2, n))
        dims = (np.full(n, L), np.full(n, W), np.full(n, H))
        snap = Snapshot.build(
            0.0, [f"v{k}" for k in range(n)], xy[0], xy[1], rng.uniform(-4, 4, n), np.ones(n), *dims
        )
        ego = int(rng.integers(0, n))
        pose = (float(snap.x_m[ego]), float(snap.y_m[ego]), float(snap.heading_rad[ego]))
        edges, owner, corners = world_edges(snap, fp, ego, 10.0)
        got_rng, ref_rng = np.random.default_rng(scene), np.random.default_rng(scene)
        got = chain.detect(
            ego, n, (snap.x_m, snap.y_m, snap.heading_rad), corners, snap.length_m, snap.width_m,
            snap.height_m, fp.edges, got_rng,
        )  # fmt: skip
        want = []
        for j in range(n):
            if j == ego:
                continue
            pre = ref_rig.precheck(pose, float(snap.x_m[j]), float(snap.y_m[j]), 0.5 * math.hypot(L, W))
            if all(pre):
                want.append(ref_rig.unseen(pose, corners[j], pre))
                continue
            box3d = box_points_from_footprint(corners[j], H)
            want.append(
                ref_rig.observe(
                    pose, box3d, corners[j], edges[owner != j], ref_rng, noise, pre, len(fp.edges)
                )
            )
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            assert g == w
            assert type(g.status) is type(w.status)
            statuses.add(w.status)
        assert got_rng.random() == ref_rng.random()
    assert "detected" in statuses and len(statuses) >= 3
