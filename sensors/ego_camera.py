"""One ego's camera rig over all targets of a pipeline frame, with one compiled call for the
geometry (:func:`camera_views`) and the detector's random draws in Python between it and eqs. (2)-(3).

For a rig of fisheye cameras (the QCar's CSI cameras: every preset rig but ``d435_rgb``),
:class:`FisheyeRigChain` gives each target the :class:`~sensors.camera.CameraDetection` that
:meth:`sensors.camera.CameraRig.observe` (or, when every camera's precheck rules the target out,
:meth:`~sensors.camera.CameraRig.unseen`) gives it, drawing the same numbers from the sensor generator
in the same order: :func:`camera_views` runs each camera's precheck (:func:`sensors.camera.may_see_circle`),
its resolution and, for the targets it lets through, the fisheye view
(:func:`sensors.kernels.fisheye_view`) against the buildings and the other vehicles, with the
arithmetic of those functions (``math.hypot`` as CPython computes it, :func:`sensors.kernels.py_hypot`);
the detection draw, the box jitter, :func:`sensors.camera.bbox_features` and the rig's merge rule stay
as they are. It exists because the per-camera, per-target calls cost more than their work.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sightline.core.kernel_cache import KERNEL_CACHE
from sightline.core.tables import CAM_STATUSES, CamStatus
from sightline.sensors import kernels
from sightline.sensors.camera import (
    EDGE_SAMPLES,
    NEAR_M,
    STATUS_ORDER,
    UNSEEN_BY_STATUS,
    CameraDetection,
    detected_box,
    detection_probability,
    unseen_detection,
)
from sightline.sensors.config import CameraConfig
from sightline.sensors.geometry import FloatArray
from sightline.sensors.lidar import OWNER_BUILDING

# columns of a camera's packed settings (FisheyeRigChain.settings)
_FWD, _LAT, _YAW, _HEIGHT, _RANGE, _HALF_LEFT, _HALF_RIGHT, _PER_FACE = range(8)
_FX, _FY, _CX, _CY, _WIDTH, _HEIGHT_PX, _MIN_FRACTION = range(8, 15)
_N_SETTINGS = 15

# columns of camera_views' result per (target, camera)
VIEW_STATUS, VIEW_FRACTION, VIEW_WHY, VIEW_X1, VIEW_Y1, VIEW_X2, VIEW_Y2 = range(7)
"""``status``: an index into :data:`core.tables.CAM_STATUSES` when the camera's result is settled
without the detector (it cannot see the target: fraction 0 or no box; negative when the precheck
settled it), 0 when the detector decides;
``fraction``: the visible fraction; ``why``: the detection chain's status index, -1 when the target is
visible enough at every stage; ``x1 .. y2``: the noise-free box, pixels (NaN without one)."""

_CAM_STATUS = tuple(CamStatus)
"""The members of :class:`core.tables.CamStatus` by index (what :class:`~sensors.camera.Camera` reports;
a precheck's shared results carry the plain strings of :data:`core.tables.CAM_STATUSES`)."""

_OUT_OF_RANGE, _OUT_OF_FOV, _FOV_OR_RANGE = 1, 2, -3
"""Indices of ``out_of_range`` and ``out_of_fov`` in :data:`core.tables.CAM_STATUSES`, and the
precheck's "the sample points decide"."""


def rig_is_fisheye(cameras: tuple[CameraConfig, ...]) -> bool:
    """Whether :class:`FisheyeRigChain` can stand for :class:`~sensors.camera.CameraRig` on this rig."""
    return all(c.lens == "fisheye" for c in cameras)


class FisheyeRigChain:
    """:func:`camera_views` and the detector for one pipeline's fisheye rig, settings packed once."""

    def __init__(self, cameras: tuple[CameraConfig, ...], noise: bool) -> None:
        self.cameras = cameras
        self.noise = noise
        s = np.zeros((len(cameras), _N_SETTINGS))
        for c, cfg in enumerate(cameras):
            half_left, half_right = cfg.fov_half_angles_rad
            s[c] = (
                cfg.forward_m, cfg.lateral_m, cfg.yaw_rad, cfg.height_m, cfg.max_range_m, half_left,
                half_right, cfg.samples_per_face, cfg.fx_px, cfg.fy_px, cfg.cx_px, cfg.cy_px,
                float(cfg.width_px), float(cfg.height_px), cfg.min_visible_fraction,
            )  # fmt: skip
        s.setflags(write=False)
        self.settings = s
        self.distortion = np.array([c.distortion for c in cameras], dtype=np.float64).reshape(-1, 4)
        self.distortion.setflags(write=False)

    def detect(
        self,
        ego: int,
        n_targets: int,
        poses: tuple[FloatArray, FloatArray, FloatArray],
        corners: FloatArray,
        length_m: FloatArray,
        width_m: FloatArray,
        height_m: FloatArray,
        building: FloatArray,
        rng: np.random.Generator,
    ) -> list[CameraDetection]:
        """The rig's detection of each of the first ``n_targets`` vehicles but ``ego`` (in snapshot
        order, ego skipped; the vehicles after them only hide): ``poses`` the snapshot's (x_m, y_m,
        heading_rad) arrays (N,), ``corners`` (N, 4, 2) the footprints, ``length_m, width_m,
        height_m`` (N,) the boxes, ``building`` (B, 2, 2) the building edges near the ego; ``rng`` the
        sensor generator (drawn from only with noise)."""
        xs, ys, hs = poses
        views = camera_views(
            ego, n_targets, xs, ys, hs, corners, length_m, width_m, height_m, building, self.settings,
            self.distortion,
        ).tolist()  # fmt: skip
        out = []
        for j, cams in enumerate(views):
            if j != ego:
                out.append(self._merge(cams, rng))
        return out

    def _merge(self, cams: list[list[float]], rng: np.random.Generator) -> CameraDetection:
        """The rig's result from each camera's view (:func:`camera_views`' rows of one target): each
        camera's result in rig order (the detector's draws included), then
        :class:`~sensors.camera.CameraRig`'s merge rule."""
        results = []
        for k, (status, frac, why, x1, y1, x2, y2) in enumerate(cams):
            if status < 0:  # as CameraRig: its shared results of a precheck
                results.append(UNSEEN_BY_STATUS[CAM_STATUSES[-int(status)]])
                continue
            if status > 0:
                results.append(unseen_detection(_CAM_STATUS[int(status)], frac))
                continue
            det = self._detector(self.cameras[k], frac, int(why), (x1, y1, x2, y2), rng)
            results.append(det._replace(camera=k) if det.detected else det)
        if len(results) == 1:
            return results[0]
        hits = [d for d in results if d.detected]
        if hits:
            return max(hits, key=lambda d: (d.visible_fraction, d.bbox_px[3] - d.bbox_px[1], -d.camera))
        best = max(results, key=lambda d: STATUS_ORDER[d.status])
        return best._replace(visible_fraction=max(d.visible_fraction for d in results))

    def _detector(
        self,
        cfg: CameraConfig,
        frac: float,
        why: int,
        bbox: tuple[float, float, float, float],
        rng: np.random.Generator,
    ) -> CameraDetection:
        """:meth:`sensors.camera.Camera.observe` from the detection decision on: a target some of
        which is seen and whose box lies in the image."""
        height_px = bbox[3] - bbox[1]
        noise = self.noise
        if noise:
            detected = bool(rng.random() < detection_probability(cfg, frac, height_px))
        else:
            detected = frac >= cfg.min_visible_fraction
        if not detected:
            if why >= 0:
                return unseen_detection(_CAM_STATUS[why], frac, bbox)
            small = noise and height_px <= cfg.min_bbox_height_px
            return unseen_detection(CamStatus.TOO_SMALL if small else CamStatus.MISSED, frac, bbox)
        return detected_box(cfg, frac, bbox, noise, rng)


@njit(cache=KERNEL_CACHE, error_model="numpy")
def _may_see(
    ex: float, ey: float, eh: float, s: np.ndarray, cx_m: float, cy_m: float, radius_m: float
) -> int:
    """:func:`sensors.camera.may_see_circle` as a code: 0 (may see), :data:`_OUT_OF_RANGE`,
    :data:`_OUT_OF_FOV` or :data:`_FOV_OR_RANGE`."""
    ce, se = math.cos(eh), math.sin(eh)
    cam_x = ex + ce * s[_FWD] - se * s[_LAT]
    cam_y = ey + se * s[_FWD] + ce * s[_LAT]
    rad = radius_m + 1e-6
    c, sn = math.cos(eh + s[_YAW]), math.sin(eh + s[_YAW])
    fwd = c * (cx_m - cam_x) + sn * (cy_m - cam_y)
    left = -sn * (cx_m - cam_x) + c * (cy_m - cam_y)
    dist = kernels.py_hypot(fwd, left)
    max_r = s[_RANGE] * (1.0 + 1e-9) + 1e-6
    if dist - rad > max_r:
        return _OUT_OF_RANGE
    unseen = _OUT_OF_FOV if dist + rad <= s[_RANGE] else _FOV_OR_RANGE
    if fwd + rad <= NEAR_M:
        return unseen
    if dist <= rad:
        return 0
    bearing, half = math.atan2(-left, fwd), math.asin(rad / dist)
    half_left, half_right = s[_HALF_LEFT], s[_HALF_RIGHT]
    lo, hi = bearing - half, bearing + half
    if lo <= half_right and hi >= -half_left:
        return 0
    two_pi = 2.0 * math.pi
    if (lo - two_pi <= half_right and hi - two_pi >= -half_left) or (
        lo + two_pi <= half_right and hi + two_pi >= -half_left
    ):
        return 0
    return unseen


@njit(cache=KERNEL_CACHE, error_model="numpy")
def _chain_status(total: int, counts: tuple[int, int, int, int], thr: float) -> int:
    """:func:`sensors.camera.chain_status` as a status index, -1 for ""."""
    for k in range(4):
        n = counts[k]
        if n == 0 or n < thr * total:
            return k + 1
    return -1


@njit(cache=KERNEL_CACHE, error_model="numpy")
def camera_views(
    ego: int,
    n_targets: int,
    xs: np.ndarray,
    ys: np.ndarray,
    hs: np.ndarray,
    corners: np.ndarray,
    length_m: np.ndarray,
    width_m: np.ndarray,
    height_m: np.ndarray,
    building: np.ndarray,
    settings: np.ndarray,
    distortion: np.ndarray,
) -> np.ndarray:
    """Every camera's view of each of the first ``n_targets`` vehicles from vehicle ``ego``:
    (n_targets, C, 7) with the columns ``VIEW_*`` (the ego's own row is meaningless; every vehicle
    occludes). See :meth:`FisheyeRigChain.detect`; ``settings``
    (C, 15) and ``distortion`` (C, 4) are the packed cameras."""
    n, n_cams = n_targets, settings.shape[0]
    out = np.full((n, n_cams, 7), np.nan)
    ex, ey, eh = xs[ego], ys[ego], hs[ego]
    edges = np.zeros((0, 2, 2))
    owner = np.zeros(0, dtype=np.int64)
    built = False
    no_edges = np.zeros((0, 2, 2))
    box = np.zeros((8, 3))
    for j in range(n):
        if j == ego:
            continue
        radius = 0.5 * kernels.py_hypot(length_m[j], width_m[j])
        for c in range(n_cams):
            s = settings[c]
            pre = _may_see(ex, ey, eh, s, xs[j], ys[j], radius)
            cam_x = ex + math.cos(eh) * s[_FWD] - math.sin(eh) * s[_LAT]
            cam_y = ey + math.sin(eh) * s[_FWD] + math.cos(eh) * s[_LAT]
            cam_h = math.pi - (math.pi - (eh + s[_YAW])) % (2.0 * math.pi)
            per_face = int(s[_PER_FACE])
            if pre == _FOV_OR_RANGE:  # decided on the sample points, no occluders needed
                total, in_range, in_view, past_b, seen = kernels.visible_counts(
                    cam_x, cam_y, cam_h, corners[j], per_face, s[_HALF_LEFT], s[_HALF_RIGHT],
                    s[_RANGE], NEAR_M, no_edges, 0,
                )  # fmt: skip
                why = _chain_status(total, (in_range, in_view, past_b, seen), s[_MIN_FRACTION])
                pre = _OUT_OF_RANGE if why == _OUT_OF_RANGE else _OUT_OF_FOV
            if pre != 0:
                out[j, c, VIEW_STATUS], out[j, c, VIEW_FRACTION], out[j, c, VIEW_WHY] = -pre, 0.0, -1
                continue
            if not built:
                edges, owner = kernels.occluder_edges(building, corners, ego, OWNER_BUILDING)
                built = True
            m = 0
            occ = np.empty((edges.shape[0], 2, 2))
            for e in range(edges.shape[0]):
                if owner[e] != j:
                    occ[m] = edges[e]
                    m += 1
            for k in range(4):
                box[k, 0], box[k, 1], box[k, 2] = corners[j, k, 0], corners[j, k, 1], 0.0
                box[k + 4, 0], box[k + 4, 1], box[k + 4, 2] = corners[j, k, 0], corners[j, k, 1], height_m[j]
            total, in_range, in_view, past_b, seen, x1, y1, x2, y2 = kernels.fisheye_view(
                (cam_x, cam_y, cam_h), (ex, ey, eh), (s[_FWD], s[_LAT], s[_YAW], s[_HEIGHT]), corners[j], box,
                (per_face, s[_HALF_LEFT], s[_HALF_RIGHT], s[_RANGE], NEAR_M), occ[:m], building.shape[0],
                (s[_FX], s[_FY], s[_CX], s[_CY], s[_WIDTH], s[_HEIGHT_PX]), distortion[c], EDGE_SAMPLES,
            )  # fmt: skip
            frac = seen / total if total else 0.0
            why = _chain_status(total, (in_range, in_view, past_b, seen), s[_MIN_FRACTION])
            status = 0
            if frac <= 0.0:
                status = why
            elif math.isnan(x1):
                status = _OUT_OF_FOV
            out[j, c, VIEW_STATUS], out[j, c, VIEW_FRACTION], out[j, c, VIEW_WHY] = status, frac, why
            out[j, c, VIEW_X1], out[j, c, VIEW_Y1], out[j, c, VIEW_X2], out[j, c, VIEW_Y2] = x1, y1, x2, y2
    return out
