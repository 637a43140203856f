"""Monocular pinhole camera: 3D box projection (OpenCV), occlusion-aware visibility, detection, eqs. (2)-(3).

Camera optical frame (OpenCV): x right, y down, z along the optical axis. The camera sits on the ego at
``(forward_m, lateral_m, height_m)`` in the ego body frame, looking along ``yaw_rad`` (level, no roll).

Visibility is decided in the ground plane: buildings are taken as infinitely tall and vehicles as
occluding footprints, so a sample point on the target is hidden when the 2D sight line from the camera
to it crosses a building edge or another vehicle's outline. The sample points lie on the sides of the
target footprint that face the camera (``samples_per_face`` per side, ends included); the visible
fraction counts those also inside the horizontal field of view and within ``max_range_m``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np

from sensors import kernels
from sensors.config import CameraConfig
from sensors.geometry import (
    FloatArray,
    mount_pose_world,
    range_bearing_xy,
)

_NEAR_M = 0.01


class CameraDetection(NamedTuple):
    """What the camera reports for one target in one frame.

    Attributes:
        visible_fraction: share of the target's camera-facing sample points seen, in [0, 1].
        bbox_true_px: noise-free projected box (x1, y1, x2, y2) clipped to the image, or None when the
            box projects outside the image or lies behind the camera, or when :func:`may_see` ruled the
            target out (then it is not projected).
        detected: whether the detector reports the target this frame.
        bbox_px: reported box (jittered when noise is on), (x1, y1, x2, y2); NaNs when not detected.
        d_m, theta_rad: eqs. (2)-(3) from ``bbox_px``, referred to the ego body centre (the camera
            mount offset added); NaN when not detected. Eq. 2 sees the near face, not the centre.
    """

    visible_fraction: float
    bbox_true_px: tuple[float, float, float, float] | None
    detected: bool
    bbox_px: tuple[float, float, float, float]
    d_m: float
    theta_rad: float


_NAN_BOX = (math.nan, math.nan, math.nan, math.nan)


def eq2_distance(fy_px: float, height_real_m: float, bbox_height_px: float) -> float:
    """Eq. (2): distance (m) from bounding-box height, d = f_y H_real / h."""
    return fy_px * height_real_m / bbox_height_px if bbox_height_px > 0 else math.nan


def eq3_bearing(fx_px: float, cx_px: float, bbox_centre_x_px: float) -> float:
    """Eq. (3): bearing (rad) of the box centre column from the optical axis, positive to the right."""
    return math.atan((bbox_centre_x_px - cx_px) / fx_px)


def camera_matrix(cfg: CameraConfig) -> FloatArray:
    """The 3x3 intrinsic matrix K."""
    return np.array([[cfg.fx_px, 0.0, cfg.cx_px], [0.0, cfg.fy_px, cfg.cy_px], [0.0, 0.0, 1.0]])


_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
_INTRINSICS: dict[int, tuple[CameraConfig, FloatArray, FloatArray]] = {}


def _intrinsics(cfg: CameraConfig) -> tuple[FloatArray, FloatArray]:
    """(K, distortion) of ``cfg``, built once per config object (read-only arrays)."""
    hit = _INTRINSICS.get(id(cfg))
    if hit is None or hit[0] is not cfg:
        k_mat = camera_matrix(cfg)
        dist = np.asarray(cfg.distortion, dtype=np.float64)
        k_mat.setflags(write=False)
        dist.setflags(write=False)
        if len(_INTRINSICS) > 64:
            _INTRINSICS.clear()
        hit = _INTRINSICS[id(cfg)] = (cfg, k_mat, dist)
    return hit[1], hit[2]


def box_points_from_footprint(corners: FloatArray, height_m: float) -> FloatArray:
    """The 8 corners (8, 3) of a vehicle box standing on the ground with footprint ``corners`` (4, 2):
    bottom 4 then top 4 (world, metres)."""
    out = np.zeros((8, 3))
    out[:4, :2] = corners
    out[4:, :2] = corners
    out[4:, 2] = height_m
    return out


def project_box(
    cfg: CameraConfig, ego_pose: tuple[float, float, float], corners_world_3d: FloatArray
) -> tuple[float, float, float, float] | None:
    """Pixel bounding box of a 3D box (8, 3 world) with ``cv2.projectPoints``, clipped to the image.

    The corners go to the OpenCV camera frame (x right, y down, z along the optical axis) and the box is
    clipped against a near plane 1 cm in front of the camera (edges crossing it are cut, see
    :func:`sensors.kernels.box_in_camera`), so partly-behind boxes project correctly. Returns None when
    nothing lies in front of the camera or the projection misses the image.
    """
    ex, ey, eh = ego_pose
    p = np.ascontiguousarray(corners_world_3d, dtype=np.float64).reshape(8, 3)
    pts = kernels.box_in_camera(
        ex, ey, eh, cfg.forward_m, cfg.lateral_m, cfg.yaw_rad, cfg.height_m, p, _NEAR_M
    )
    if len(pts) == 0:
        return None
    k_mat, dist = _intrinsics(cfg)
    img, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), _ZERO3, _ZERO3, k_mat, dist)
    uv = img.reshape(-1, 2)
    x1, y1 = uv.min(axis=0)
    x2, y2 = uv.max(axis=0)
    x1, x2 = max(float(x1), 0.0), min(float(x2), float(cfg.width_px))
    y1, y2 = max(float(y1), 0.0), min(float(y2), float(cfg.height_px))
    if x2 <= x1 or y2 <= y1:
        return None
    return (x1, y1, x2, y2)


def visible_fraction(
    cfg: CameraConfig,
    ego_pose: tuple[float, float, float],
    target_corners: FloatArray,
    occluder_edges: FloatArray,
) -> float:
    """Share of the target's camera-facing sample points that lie in the horizontal FOV, within range,
    and whose ground-plane sight line from the camera crosses no occluder edge (E, 2, 2).

    The sample points are ``samples_per_face`` evenly spaced points (ends included) on each side of the
    footprint whose outward normal points at the camera; none when the camera is inside the footprint
    (fraction 0). Counted in :func:`sensors.kernels.visible_fraction`."""
    c = np.ascontiguousarray(target_corners, dtype=np.float64).reshape(4, 2)
    cam_x, cam_y, cam_h = mount_pose_world(*ego_pose, cfg.forward_m, cfg.lateral_m, cfg.yaw_rad)
    half_left, half_right = cfg.fov_half_angles_rad
    edges = np.ascontiguousarray(occluder_edges, dtype=np.float64).reshape(-1, 2, 2)
    return float(
        kernels.visible_fraction(
            cam_x,
            cam_y,
            cam_h,
            c,
            cfg.samples_per_face,
            half_left,
            half_right,
            cfg.max_range_m,
            _NEAR_M,
            edges,
        )
    )


def fov_polygon(cfg: CameraConfig, ego_pose: tuple[float, float, float]) -> FloatArray:
    """World polygon (K, 2) of the camera's horizontal field of view out to ``max_range_m`` (for drawing)."""
    cam_x, cam_y, cam_h = mount_pose_world(*ego_pose, cfg.forward_m, cfg.lateral_m, cfg.yaw_rad)
    half_left = math.atan(cfg.cx_px / cfg.fx_px)
    half_right = math.atan((cfg.width_px - cfg.cx_px) / cfg.fx_px)
    a = cam_h + np.linspace(half_left, -half_right, 24)
    arc = np.column_stack([cam_x + cfg.max_range_m * np.cos(a), cam_y + cfg.max_range_m * np.sin(a)])
    return np.vstack([[cam_x, cam_y], arc])


def detection_probability(cfg: CameraConfig, fraction: float, bbox_height_px: float) -> float:
    """Noisy-detector probability: ``max_detection_probability`` x a logistic step in visible fraction
    around ``min_visible_fraction`` x a saturating rise with box height above ``min_bbox_height_px``."""
    if fraction <= 0.0 or bbox_height_px <= cfg.min_bbox_height_px:
        return 0.0
    s_vis = 1.0 / (1.0 + math.exp(-(fraction - cfg.min_visible_fraction) / cfg.visible_fraction_slope))
    s_size = 1.0 - math.exp(-(bbox_height_px - cfg.min_bbox_height_px) / cfg.bbox_height_scale_px)
    return cfg.max_detection_probability * s_vis * s_size


def bbox_features(cfg: CameraConfig, bbox_px: tuple[float, float, float, float]) -> tuple[float, float]:
    """Eqs. (2)-(3) on a box, then referred to the ego body centre: (d_m, theta_rad)."""
    x1, y1, x2, y2 = bbox_px
    d_cam = eq2_distance(cfg.fy_px, cfg.target_height_m, y2 - y1)
    th_cam = eq3_bearing(cfg.fx_px, cfg.cx_px, 0.5 * (x1 + x2))
    if not math.isfinite(d_cam):
        return math.nan, math.nan
    cx, cy = d_cam * math.cos(th_cam), -d_cam * math.sin(th_cam)
    cyaw, syaw = math.cos(cfg.yaw_rad), math.sin(cfg.yaw_rad)
    return range_bearing_xy(cfg.forward_m + cyaw * cx - syaw * cy, cfg.lateral_m + syaw * cx + cyaw * cy)


def may_see(
    cfg: CameraConfig, ego_pose: tuple[float, float, float], target_corners: FloatArray | list[list[float]]
) -> bool:
    """Cheap exact pre-test of :func:`visible_fraction`: False only when the fraction is surely 0.
    ``target_corners``: the (4, 2) footprint, as an array or as nested lists.

    Every footprint point lies in the corners' circle about their mean (see :func:`may_see_circle`).
    """
    pts = target_corners if isinstance(target_corners, list) else np.reshape(target_corners, (4, 2)).tolist()
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = pts
    mx, my = 0.25 * (x0 + x1 + x2 + x3), 0.25 * (y0 + y1 + y2 + y3)
    hyp = math.hypot
    rad = max(hyp(x0 - mx, y0 - my), hyp(x1 - mx, y1 - my), hyp(x2 - mx, y2 - my), hyp(x3 - mx, y3 - my))
    return may_see_circle(cfg, ego_pose, mx, my, rad)


def may_see_circle(
    cfg: CameraConfig, ego_pose: tuple[float, float, float], cx_m: float, cy_m: float, radius_m: float
) -> bool:
    """:func:`may_see` for a target known to lie within ``radius_m`` of ``(cx_m, cy_m)`` (a box: its
    centre and half diagonal). The fraction is 0 when that circle (widened by 1 um for rounding) lies
    beyond ``max_range_m``, behind the camera, or wholly outside the horizontal FOV (its bearing interval
    misses ``[-half_left, half_right]``). Scalar math only (a few microseconds)."""
    ex, ey, eh = ego_pose
    ce, se = math.cos(eh), math.sin(eh)
    cam_x = ex + ce * cfg.forward_m - se * cfg.lateral_m
    cam_y = ey + se * cfg.forward_m + ce * cfg.lateral_m
    rad = radius_m + 1e-6
    c, s = math.cos(eh + cfg.yaw_rad), math.sin(eh + cfg.yaw_rad)
    fwd = c * (cx_m - cam_x) + s * (cy_m - cam_y)
    left = -s * (cx_m - cam_x) + c * (cy_m - cam_y)
    dist = math.hypot(fwd, left)
    if dist - rad > cfg.max_range_m * (1.0 + 1e-9) + 1e-6 or fwd + rad <= _NEAR_M:
        return False
    if dist <= rad:
        return True
    bearing, half = math.atan2(-left, fwd), math.asin(rad / dist)
    half_left, half_right = cfg.fov_half_angles_rad
    lo, hi = bearing - half, bearing + half
    # the interval is at most pi wide and the FOV lies within (-pi/2, pi/2), so one shift suffices
    if lo <= half_right and hi >= -half_left:
        return True
    two_pi = 2.0 * math.pi
    return (lo - two_pi <= half_right and hi - two_pi >= -half_left) or (
        lo + two_pi <= half_right and hi + two_pi >= -half_left
    )


UNSEEN = CameraDetection(0.0, None, False, _NAN_BOX, math.nan, math.nan)
"""What :meth:`Camera.observe` reports when :func:`may_see` rules the target out."""


class Camera:
    """The camera sensor: ``observe`` one target from one ego in one frame."""

    def __init__(self, cfg: CameraConfig) -> None:
        self.cfg = cfg

    def observe(
        self,
        ego_pose: tuple[float, float, float],
        target_box_3d: FloatArray,
        target_corners: FloatArray,
        occluder_edges: FloatArray,
        rng: np.random.Generator,
        noise: bool,
        prechecked: bool = False,
    ) -> CameraDetection:
        """Detect one target.

        Args:
            ego_pose: ego body centre (x_m, y_m, heading_rad), world.
            target_box_3d: (8, 3) world corners of the target box (:func:`box_points_from_footprint`).
            target_corners: (4, 2) footprint of the target.
            occluder_edges: (E, 2, 2) building edges and other vehicles' outlines (not ego's, not target's).
            rng: the sensor generator (draws only when ``noise``: one uniform, then 4 normals if detected).
            noise: False: detected iff visible fraction >= ``min_visible_fraction``, box exact.
            prechecked: the caller has seen :func:`may_see` (or :func:`may_see_circle`) return True for
                this pose and target.
        """
        cfg = self.cfg
        if not prechecked and not may_see(cfg, ego_pose, target_corners):
            return UNSEEN
        bbox = project_box(cfg, ego_pose, target_box_3d)
        frac = visible_fraction(cfg, ego_pose, target_corners, occluder_edges) if bbox is not None else 0.0
        if bbox is None or frac <= 0.0:
            return CameraDetection(frac, bbox, False, _NAN_BOX, math.nan, math.nan)
        if noise:
            p = detection_probability(cfg, frac, bbox[3] - bbox[1])
            detected = bool(rng.random() < p)
        else:
            detected = frac >= cfg.min_visible_fraction
        if not detected:
            return CameraDetection(frac, bbox, False, _NAN_BOX, math.nan, math.nan)
        meas = bbox
        if noise and cfg.bbox_noise_px > 0:
            j = rng.normal(0.0, cfg.bbox_noise_px, 4)
            x1, x2 = sorted((bbox[0] + j[0], bbox[2] + j[2]))
            y1, y2 = sorted((bbox[1] + j[1], bbox[3] + j[3]))
            x1, x2 = max(x1, 0.0), min(x2, float(cfg.width_px))
            y1, y2 = max(y1, 0.0), min(y2, float(cfg.height_px))
            meas = (x1, y1, max(x2, x1 + 1.0), max(y2, y1 + 1.0))
        d, th = bbox_features(cfg, meas)
        return CameraDetection(frac, bbox, True, meas, d, th)
