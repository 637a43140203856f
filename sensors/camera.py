"""Cameras: 3D box projection through a pinhole or fisheye lens (OpenCV), occlusion-aware visibility,
detection with a reason when there is none, eqs. (2)-(3) on the undistorted box, and the rig that
merges several cameras of one ego.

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

from sightline.core.tables import CAM_STATUSES, CamStatus
from sightline.sensors import kernels
from sightline.sensors.config import CameraConfig
from sightline.sensors.geometry import (
    FloatArray,
    mount_pose_world,
    range_bearing_xy,
)

NEAR_M = 0.01
"""Points closer than this in front of a camera (m) are behind its image plane: not seen."""


class CameraDetection(NamedTuple):
    """What the camera (or the rig) reports for one target in one frame.

    Attributes:
        visible_fraction: share of the target's camera-facing sample points seen, in [0, 1].
        bbox_true_px: noise-free box (x1, y1, x2, y2) in the (distorted) image, clipped to it, or None
            when the box projects outside the image or lies behind the camera, or when the target was
            ruled out before projecting it.
        detected: whether the detector reports the target this frame.
        bbox_px: reported box (jittered when noise is on), (x1, y1, x2, y2); NaNs when not detected.
        d_m, theta_rad: eqs. (2)-(3) on the undistorted ``bbox_px``, referred to the ego body centre
            (:func:`bbox_features`); NaN when not detected.
        status: why the target was or was not reported, one of :data:`core.tables.CAM_STATUSES`.
        camera: index of the rig camera the detection comes from (-1 when not detected).
    """

    visible_fraction: float
    bbox_true_px: tuple[float, float, float, float] | None
    detected: bool
    bbox_px: tuple[float, float, float, float]
    d_m: float
    theta_rad: float
    status: str = CamStatus.OUT_OF_RANGE
    camera: int = -1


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


EDGE_SAMPLES = 7
"""Points per box edge (ends included) projected through a fisheye lens, whose image of a straight
edge is curved (a pinhole's is straight: its corners suffice)."""


def project_points(cfg: CameraConfig, pts_camera: FloatArray) -> FloatArray:
    """Pixel coordinates (N, 2) of camera-frame points (N, 3) in front of the camera, through the lens
    model (``cv2.projectPoints`` or ``cv2.fisheye.projectPoints``)."""
    k_mat, dist = _intrinsics(cfg)
    obj = np.ascontiguousarray(pts_camera, dtype=np.float64).reshape(-1, 1, 3)
    if cfg.lens == "fisheye":
        img, _ = cv2.fisheye.projectPoints(obj, _ZERO3.reshape(1, 1, 3), _ZERO3.reshape(1, 1, 3), k_mat, dist)
    else:
        img, _ = cv2.projectPoints(obj, _ZERO3, _ZERO3, k_mat, dist)
    return np.asarray(img, dtype=np.float64).reshape(-1, 2)


def undistort_pixels(cfg: CameraConfig, uv_px: FloatArray) -> FloatArray:
    """Pixels (N, 2) of the (distorted) image to the ideal pinhole image of the same K (N, 2): the
    inverse of :func:`project_points` (``cv2.undistortPoints`` with ``P = K``; for a fisheye the
    compiled :func:`sensors.kernels.fisheye_undistort`, checked against ``cv2.fisheye.undistortPoints``
    in the tests). Identity for a pinhole without distortion."""
    uv = np.ascontiguousarray(uv_px, dtype=np.float64).reshape(-1, 1, 2)
    k_mat, dist = _intrinsics(cfg)
    if cfg.lens == "fisheye":
        return np.asarray(
            kernels.fisheye_undistort(uv.reshape(-1, 2), cfg.fx_px, cfg.fy_px, cfg.cx_px, cfg.cy_px, dist)
        )
    if any(dist):
        out = cv2.undistortPoints(uv, k_mat, dist, P=k_mat)
    else:
        return uv.reshape(-1, 2)
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def project_box(
    cfg: CameraConfig, ego_pose: tuple[float, float, float], corners_world_3d: FloatArray
) -> tuple[float, float, float, float] | None:
    """Pixel bounding box of a 3D box (8, 3 world) through the camera's lens, clipped to the image.

    The corners go to the OpenCV camera frame (x right, y down, z along the optical axis) and the box is
    clipped against a near plane 1 cm in front of the camera (edges crossing it are cut, see
    :func:`sensors.kernels.box_in_camera`), so partly-behind boxes project correctly; through a fisheye
    the edges are sampled too (:data:`EDGE_SAMPLES` points each), as their images curve. Returns None
    when nothing lies in front of the camera or the projection misses the image.
    """
    ex, ey, eh = ego_pose
    p = np.ascontiguousarray(corners_world_3d, dtype=np.float64).reshape(8, 3)
    samples = EDGE_SAMPLES if cfg.lens == "fisheye" else 2
    pts = kernels.box_in_camera(
        ex, ey, eh, cfg.forward_m, cfg.lateral_m, cfg.yaw_rad, cfg.height_m, p, NEAR_M, samples
    )
    if len(pts) == 0:
        return None
    if cfg.lens == "fisheye":
        _, dist = _intrinsics(cfg)
        x1, y1, x2, y2 = kernels.fisheye_bbox(pts, cfg.fx_px, cfg.fy_px, cfg.cx_px, cfg.cy_px, dist)
    else:
        uv = project_points(cfg, pts)
        x1, y1 = uv.min(axis=0)
        x2, y2 = uv.max(axis=0)
    x1, x2 = max(float(x1), 0.0), min(float(x2), float(cfg.width_px))
    y1, y2 = max(float(y1), 0.0), min(float(y2), float(cfg.height_px))
    if x2 <= x1 or y2 <= y1:
        return None
    return (x1, y1, x2, y2)


class VisibleCounts(NamedTuple):
    """Sample points on the target's camera-facing sides, stage by stage (:func:`visible_counts`)."""

    total: int
    in_range: int
    in_view: int
    past_buildings: int
    seen: int

    @property
    def fraction(self) -> float:
        """The visible fraction: seen / total (0 when no side faces the camera)."""
        return self.seen / self.total if self.total else 0.0


def visible_counts(
    cfg: CameraConfig,
    ego_pose: tuple[float, float, float],
    target_corners: FloatArray,
    occluder_edges: FloatArray,
    n_building_edges: int | None = None,
) -> VisibleCounts:
    """Count the target's camera-facing sample points that lie within range, of those in the
    horizontal FOV, of those whose ground-plane sight line from the camera crosses no building edge (the
    first ``n_building_edges`` of ``occluder_edges`` (E, 2, 2); all when None), and of those no other
    occluder edge either (other vehicles' outlines).

    The sample points are ``samples_per_face`` evenly spaced points (ends included) on each side of the
    footprint whose outward normal points at the camera; none when the camera is inside the footprint.
    Counted in :func:`sensors.kernels.visible_counts`."""
    c = np.ascontiguousarray(target_corners, dtype=np.float64).reshape(4, 2)
    cam_x, cam_y, cam_h = mount_pose_world(*ego_pose, cfg.forward_m, cfg.lateral_m, cfg.yaw_rad)
    half_left, half_right = cfg.fov_half_angles_rad
    edges = np.ascontiguousarray(occluder_edges, dtype=np.float64).reshape(-1, 2, 2)
    nb = len(edges) if n_building_edges is None else int(n_building_edges)
    return VisibleCounts(
        *kernels.visible_counts(
            cam_x,
            cam_y,
            cam_h,
            c,
            cfg.samples_per_face,
            half_left,
            half_right,
            cfg.max_range_m,
            NEAR_M,
            edges,
            nb,
        )
    )


def fov_polygon(cfg: CameraConfig, ego_pose: tuple[float, float, float]) -> FloatArray:
    """World polygon (K, 2) of the camera's horizontal field of view out to ``max_range_m`` (for drawing)."""
    cam_x, cam_y, cam_h = mount_pose_world(*ego_pose, cfg.forward_m, cfg.lateral_m, cfg.yaw_rad)
    half_left, half_right = cfg.fov_half_angles_rad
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
    """Eqs. (2)-(3) on the undistorted box, then referred to the ego body centre: (d_m, theta_rad).

    The box's top-centre, bottom-centre and centre pixels are undistorted to the ideal pinhole image of
    the same K (:func:`undistort_pixels`; nothing to do for a pinhole without distortion). Eq. 2 on the
    undistorted height gives the depth along the optical axis (a vertical edge of height H at depth z
    is f_y H / z tall), eq. 3 the bearing of the centre column, and the range is depth / cos(bearing).
    The box's height is that of its nearest vertical edge, so the point found is the near face, not the
    centre (the association gates allow for it).
    """
    x1, y1, x2, y2 = bbox_px
    xc, yc = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
    if cfg.lens == "fisheye":  # undistort_pixels of the three pixels, in one compiled call
        dist = _intrinsics(cfg)[1]
        top, bottom, u = kernels.fisheye_column(
            xc, y1, y2, yc, cfg.fx_px, cfg.fy_px, cfg.cx_px, cfg.cy_px, dist
        )
        h = bottom - top
    elif any(cfg.distortion):
        (_, top), (_, bottom), (u, _) = undistort_pixels(cfg, np.array([[xc, y1], [xc, y2], [xc, yc]]))
        h, u = float(bottom - top), float(u)
    else:
        h, u = y2 - y1, xc
    depth = eq2_distance(cfg.fy_px, cfg.target_height_m, h)
    if not math.isfinite(depth):
        return math.nan, math.nan
    th_cam = eq3_bearing(cfg.fx_px, cfg.cx_px, u)
    d_cam = depth / math.cos(th_cam)
    cx, cy = d_cam * math.cos(th_cam), -d_cam * math.sin(th_cam)
    cyaw, syaw = math.cos(cfg.yaw_rad), math.sin(cfg.yaw_rad)
    return range_bearing_xy(cfg.forward_m + cyaw * cx - syaw * cy, cfg.lateral_m + syaw * cx + cyaw * cy)


def may_see_circle(
    cfg: CameraConfig, ego_pose: tuple[float, float, float], cx_m: float, cy_m: float, radius_m: float
) -> str:
    """Cheap exact pre-test of :func:`visible_counts` for a target known to lie within ``radius_m`` of
    ``(cx_m, cy_m)`` (a box: its centre and half diagonal): "" when the camera may see it, else why it
    surely cannot: ``out_of_range`` when that circle (widened by 1 um for rounding) lies beyond
    ``max_range_m``; ``out_of_fov`` when it lies behind the camera or wholly outside the horizontal FOV
    (its bearing interval misses ``[-half_left, half_right]``) and wholly within range; ``fov_or_range``
    when it is outside the FOV and straddles the range (the sample points decide). Scalar math only (a
    few microseconds)."""
    ex, ey, eh = ego_pose
    ce, se = math.cos(eh), math.sin(eh)
    cam_x = ex + ce * cfg.forward_m - se * cfg.lateral_m
    cam_y = ey + se * cfg.forward_m + ce * cfg.lateral_m
    rad = radius_m + 1e-6
    c, s = math.cos(eh + cfg.yaw_rad), math.sin(eh + cfg.yaw_rad)
    fwd = c * (cx_m - cam_x) + s * (cy_m - cam_y)
    left = -s * (cx_m - cam_x) + c * (cy_m - cam_y)
    dist = math.hypot(fwd, left)
    max_r = cfg.max_range_m * (1.0 + 1e-9) + 1e-6
    if dist - rad > max_r:
        return CamStatus.OUT_OF_RANGE
    unseen = CamStatus.OUT_OF_FOV if dist + rad <= cfg.max_range_m else "fov_or_range"
    if fwd + rad <= NEAR_M:
        return unseen
    if dist <= rad:
        return ""
    bearing, half = math.atan2(-left, fwd), math.asin(rad / dist)
    half_left, half_right = cfg.fov_half_angles_rad
    lo, hi = bearing - half, bearing + half
    # the interval is at most pi wide and the FOV lies within (-pi/2, pi/2), so one shift suffices
    if lo <= half_right and hi >= -half_left:
        return ""
    two_pi = 2.0 * math.pi
    if (lo - two_pi <= half_right and hi - two_pi >= -half_left) or (
        lo + two_pi <= half_right and hi + two_pi >= -half_left
    ):
        return ""
    return unseen


def footprint_circle(target_corners: FloatArray | list[list[float]]) -> tuple[float, float, float]:
    """(centre x, centre y, radius) of the circle about a footprint's (4, 2) corner mean through its
    farthest corner: every footprint point lies inside it (the input of :func:`may_see_circle`)."""
    pts = target_corners if isinstance(target_corners, list) else np.reshape(target_corners, (4, 2)).tolist()
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = pts
    mx, my = 0.25 * (x0 + x1 + x2 + x3), 0.25 * (y0 + y1 + y2 + y3)
    hyp = math.hypot
    rad = max(hyp(x0 - mx, y0 - my), hyp(x1 - mx, y1 - my), hyp(x2 - mx, y2 - my), hyp(x3 - mx, y3 - my))
    return mx, my, rad


STATUS_ORDER = {name: k for k, name in enumerate(CAM_STATUSES[1:])}
"""How far along the detection chain each non-detection status got (a rig reports its best camera's)."""


def detected_box(
    cfg: CameraConfig,
    frac: float,
    bbox: tuple[float, float, float, float],
    noise: bool,
    rng: np.random.Generator,
) -> CameraDetection:
    """The detection of a target the detector found: its true box ``bbox`` (px), with noise jittered by
    four normal draws of ``cfg.bbox_noise_px`` (sorted per axis, clipped to the image, at least 1 px
    wide and high), and the range and bearing of that measured box (eqs. 2-3)."""
    meas = bbox
    if noise and cfg.bbox_noise_px > 0:
        j = rng.normal(0.0, cfg.bbox_noise_px, 4)
        x1, x2 = sorted((bbox[0] + j[0], bbox[2] + j[2]))
        y1, y2 = sorted((bbox[1] + j[1], bbox[3] + j[3]))
        x1, x2 = max(x1, 0.0), min(x2, float(cfg.width_px))
        y1, y2 = max(y1, 0.0), min(y2, float(cfg.height_px))
        meas = (x1, y1, max(x2, x1 + 1.0), max(y2, y1 + 1.0))
    d, th = bbox_features(cfg, meas)
    return CameraDetection(frac, bbox, True, meas, d, th, CamStatus.DETECTED, 0)


def unseen_detection(
    status: str, fraction: float = 0.0, bbox: tuple[float, float, float, float] | None = None
) -> CameraDetection:
    """A target no camera reports, with the reason ``status``, the ``fraction`` of it in sight and,
    where it was projected, its ``bbox``."""
    return CameraDetection(fraction, bbox, False, _NAN_BOX, math.nan, math.nan, status)


UNSEEN_BY_STATUS = {status: unseen_detection(status) for status in CAM_STATUSES[1:]}
"""What a camera reports for a target it could not see, per reason (shared, immutable)."""


def chain_status(cfg: CameraConfig, counts: VisibleCounts) -> str:
    """The first stage of the detection chain at which too little of the target is left: the share of
    facing sample points within range, then also in view, then past the buildings, then past every
    occluder, each against ``min_visible_fraction`` (a zero share always stops it). "" when the target
    is visible enough at every stage."""
    thr = cfg.min_visible_fraction
    total = counts.total
    for status, n in (
        (CamStatus.OUT_OF_RANGE, counts.in_range),
        (CamStatus.OUT_OF_FOV, counts.in_view),
        (CamStatus.OCCLUDED_BUILDING, counts.past_buildings),
        (CamStatus.OCCLUDED_VEHICLE, counts.seen),
    ):
        if n == 0 or n < thr * total:
            return status
    return ""


class Camera:
    """One camera: ``observe`` one target from one ego in one frame."""

    def __init__(self, cfg: CameraConfig) -> None:
        self.cfg = cfg
        half_left, half_right = cfg.fov_half_angles_rad
        self._mount = (cfg.forward_m, cfg.lateral_m, cfg.yaw_rad, cfg.height_m)
        self._sampling = (cfg.samples_per_face, half_left, half_right, cfg.max_range_m, NEAR_M)
        self._lens = (cfg.fx_px, cfg.fy_px, cfg.cx_px, cfg.cy_px, float(cfg.width_px), float(cfg.height_px))

    def view(
        self,
        ego_pose: tuple[float, float, float],
        target_box_3d: FloatArray,
        target_corners: FloatArray,
        occluder_edges: FloatArray,
        n_building_edges: int | None = None,
    ) -> tuple[VisibleCounts, tuple[float, float, float, float] | None]:
        """:func:`visible_counts` and, when some sample point is seen, :func:`project_box` (else None);
        for a fisheye lens both in one compiled call (:func:`sensors.kernels.fisheye_view`), equal to the
        two functions bit for bit (tested)."""
        cfg = self.cfg
        if cfg.lens != "fisheye":
            counts = visible_counts(cfg, ego_pose, target_corners, occluder_edges, n_building_edges)
            some = counts.total > 0 and counts.seen > 0
            return counts, project_box(cfg, ego_pose, target_box_3d) if some else None
        edges = np.ascontiguousarray(occluder_edges, dtype=np.float64).reshape(-1, 2, 2)
        total, in_range, in_view, past_b, seen, x1, y1, x2, y2 = kernels.fisheye_view(
            mount_pose_world(*ego_pose, cfg.forward_m, cfg.lateral_m, cfg.yaw_rad),
            ego_pose,
            self._mount,
            np.ascontiguousarray(target_corners, dtype=np.float64).reshape(4, 2),
            np.ascontiguousarray(target_box_3d, dtype=np.float64).reshape(8, 3),
            self._sampling,
            edges,
            len(edges) if n_building_edges is None else int(n_building_edges),
            self._lens,
            _intrinsics(cfg)[1],
            EDGE_SAMPLES,
        )
        box = None if math.isnan(x1) else (x1, y1, x2, y2)
        return VisibleCounts(total, in_range, in_view, past_b, seen), box

    def resolve_unseen(
        self, ego_pose: tuple[float, float, float], target_corners: FloatArray | None, status: str
    ) -> str:
        """A precheck's ``fov_or_range`` decided on the sample points (no occluders needed; the target's
        footprint ``target_corners`` (4, 2) is needed only then)."""
        if status != "fov_or_range" or target_corners is None:
            return status
        counts = visible_counts(self.cfg, ego_pose, np.asarray(target_corners), _NO_EDGES)
        out = chain_status(self.cfg, counts) == CamStatus.OUT_OF_RANGE
        return CamStatus.OUT_OF_RANGE if out else CamStatus.OUT_OF_FOV

    def observe(
        self,
        ego_pose: tuple[float, float, float],
        target_box_3d: FloatArray,
        target_corners: FloatArray,
        occluder_edges: FloatArray,
        rng: np.random.Generator,
        noise: bool,
        prechecked: bool = False,
        n_building_edges: int | None = None,
    ) -> CameraDetection:
        """Detect one target; the result's ``status`` says why it was or was not reported.

        Args:
            ego_pose: ego body centre (x_m, y_m, heading_rad), world.
            target_box_3d: (8, 3) world corners of the target box (:func:`box_points_from_footprint`).
            target_corners: (4, 2) footprint of the target.
            occluder_edges: (E, 2, 2) building edges, then other vehicles' outlines (not ego's, not
                target's).
            rng: the sensor generator (draws only when ``noise`` and the target is in view and
                projects into the image: one uniform, then 4 normals if detected).
            noise: False: detected iff visible fraction >= ``min_visible_fraction``, box exact.
            prechecked: the caller has seen :func:`may_see_circle` return "" for this pose and target.
            n_building_edges: how many of ``occluder_edges`` are buildings (None: all).
        """
        cfg = self.cfg
        if not prechecked:
            pre = may_see_circle(cfg, ego_pose, *footprint_circle(target_corners))
            if pre:
                return UNSEEN_BY_STATUS[self.resolve_unseen(ego_pose, target_corners, pre)]
        counts, bbox = self.view(ego_pose, target_box_3d, target_corners, occluder_edges, n_building_edges)
        frac = counts.fraction
        why = chain_status(cfg, counts)  # nonempty whenever nothing is seen
        if frac <= 0.0:
            return unseen_detection(why, frac)
        if bbox is None:
            return unseen_detection(CamStatus.OUT_OF_FOV, frac)
        height_px = bbox[3] - bbox[1]
        if noise:
            p = detection_probability(cfg, frac, height_px)
            detected = bool(rng.random() < p)
        else:
            detected = frac >= cfg.min_visible_fraction
        if not detected:
            if not why:
                small = noise and height_px <= cfg.min_bbox_height_px
                why = CamStatus.TOO_SMALL if small else CamStatus.MISSED
            return unseen_detection(why, frac, bbox)
        return detected_box(cfg, frac, bbox, noise, rng)


_NO_EDGES = np.zeros((0, 2, 2))
_NO_EDGES.setflags(write=False)


class CameraRig:
    """The cameras of one ego (``sensors.cameras``): each observes the target, and the rig reports one
    detection per target.

    Merge rule: when cameras detect the target, the detection of the one that sees the largest share of
    it (ties: the taller box, then the lower index) is the rig's, with ``camera`` its index; otherwise
    the rig's status is the one of the camera that got furthest along the detection chain
    (:data:`STATUS_ORDER`) and its visible fraction the largest any camera saw. Cameras observe in rig
    order and each draws only what :meth:`Camera.observe` draws.
    """

    def __init__(self, cameras: tuple[CameraConfig, ...]) -> None:
        self.cameras = tuple(Camera(c) for c in cameras)
        self._cfgs = tuple(cameras)

    def precheck(
        self, ego_pose: tuple[float, float, float], cx_m: float, cy_m: float, radius_m: float
    ) -> list[str]:
        """Each camera's :func:`may_see_circle` ("" or why it surely cannot see the target)."""
        return [may_see_circle(cfg, ego_pose, cx_m, cy_m, radius_m) for cfg in self._cfgs]

    def unseen(
        self, ego_pose: tuple[float, float, float], target_corners: FloatArray | None, pre: list[str]
    ) -> CameraDetection:
        """The rig's result when every camera's precheck ruled the target out (``pre``)."""
        if "fov_or_range" in pre:
            pre = [
                cam.resolve_unseen(ego_pose, target_corners, p)
                for cam, p in zip(self.cameras, pre, strict=True)
            ]
        return UNSEEN_BY_STATUS[max(pre, key=STATUS_ORDER.__getitem__)]

    def observe(
        self,
        ego_pose: tuple[float, float, float],
        target_box_3d: FloatArray,
        target_corners: FloatArray,
        occluder_edges: FloatArray,
        rng: np.random.Generator,
        noise: bool,
        pre: list[str],
        n_building_edges: int | None = None,
    ) -> CameraDetection:
        """Observe one target with every camera whose precheck (``pre``) let it through and merge."""
        if len(self.cameras) == 1 and not pre[0]:  # one camera: nothing to merge
            return self.cameras[0].observe(
                ego_pose, target_box_3d, target_corners, occluder_edges, rng, noise, True, n_building_edges
            )
        results: list[CameraDetection] = []
        for k, (cam, p) in enumerate(zip(self.cameras, pre, strict=True)):
            if p:
                results.append(UNSEEN_BY_STATUS[cam.resolve_unseen(ego_pose, target_corners, p)])
                continue
            det = cam.observe(
                ego_pose, target_box_3d, target_corners, occluder_edges, rng, noise, True, n_building_edges
            )
            results.append(det._replace(camera=k) if det.detected else det)
        hits = [d for d in results if d.detected]
        if hits:
            return max(hits, key=lambda d: (d.visible_fraction, d.bbox_px[3] - d.bbox_px[1], -d.camera))
        best = max(results, key=lambda d: STATUS_ORDER[d.status])
        return best._replace(visible_fraction=max(d.visible_fraction for d in results))
