"""2D planar LiDAR: exact vectorized ray casting against buildings and vehicles, noise, segmentation.

Ray k of a scan points at ``yaw_rad + k * angular_resolution_rad`` in the ego body frame (counter-
clockwise). The whole scan is taken at the frame time (no rotation skew). Ranges are NaN where a ray
has no return (nothing within range, inside the blind zone, or a dropout).

Segmentation walks the returns in angle order and breaks a cluster where consecutive returns are farther
apart than ``cluster_gap_m + cluster_gap_factor * r * resolution`` (adaptive breakpoint), or where more
than ``max_missing_rays`` rays in a row returned nothing. The scan is circular: a cluster straddling
ray 0 is joined. Each cluster records whether its ends are *truncated*: the ray just outside the end
hit something nearer, so the object may continue behind an occluder.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sightline.core.tables import LIDAR_STATUSES
from sightline.sensors import kernels
from sightline.sensors.config import LidarConfig
from sightline.sensors.geometry import FloatArray, cast_scan_rays, mount_pose_world

OWNER_NONE = -1
"""``Scan.owner`` for rays without a return."""
OWNER_BUILDING = -2
"""``Scan.owner`` for returns from a building."""


@dataclass(frozen=True)
class Scan:
    """One 360 deg scan.

    Attributes:
        angles_rad: (R,) ray angles in the LiDAR frame (0 along the mount axis, counter-clockwise).
        ranges_m: (R,) measured range, NaN without return.
        owner: (R,) what each ray hit: a vehicle's index in the snapshot, :data:`OWNER_BUILDING`, or
            :data:`OWNER_NONE` (simulation labels, for rendering and diagnostics only).
        pose: LiDAR (x_m, y_m, heading_rad) in the world.
    """

    angles_rad: FloatArray
    ranges_m: FloatArray
    owner: NDArray[np.int64]
    pose: tuple[float, float, float]

    def points_world(self) -> FloatArray:
        """(K, 2) world coordinates of the valid returns only."""
        ok = np.isfinite(self.ranges_m)
        x, y, h = self.pose
        a = self.angles_rad[ok] + h
        r = self.ranges_m[ok]
        return np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])


@dataclass(frozen=True)
class Cluster:
    """A run of neighbouring returns.

    Attributes:
        rays: (K,) ray indices in scan order (may wrap past the last ray).
        points: (K, 2) points in the LiDAR frame, metres.
        start_truncated, end_truncated: the ray before the first / after the last hit something nearer.
    """

    rays: NDArray[np.int64]
    points: FloatArray
    start_truncated: bool
    end_truncated: bool


def neighbour_rays(scan: Scan, cluster: Cluster) -> tuple[tuple[float, float], tuple[float, float]]:
    """(angle_rad, range_m) of the rays just before and after ``cluster`` (range ``inf`` without return)."""
    n = len(scan.ranges_m)
    out = []
    for k in ((int(cluster.rays[0]) - 1) % n, (int(cluster.rays[-1]) + 1) % n):
        r = float(scan.ranges_m[k])
        out.append((float(scan.angles_rad[k]), r if math.isfinite(r) else math.inf))
    return out[0], out[1]


@functools.lru_cache(maxsize=8)
def _ray_angles(n_rays: int) -> FloatArray:
    ang = np.arange(n_rays, dtype=np.float64) * (2.0 * math.pi / n_rays)
    ang.setflags(write=False)
    return ang


@functools.lru_cache(maxsize=8)
def ray_trig(n_rays: int) -> tuple[FloatArray, FloatArray]:
    """Read-only cosines and sines of the ray angles of an ``n_rays`` scan."""
    ang = _ray_angles(n_rays)
    c, s = np.cos(ang), np.sin(ang)
    c.setflags(write=False)
    s.setflags(write=False)
    return c, s


def ray_angles(cfg: LidarConfig) -> FloatArray:
    """(R,) ray angles in the LiDAR frame, radians, starting at 0 (one read-only array per ray count)."""
    return _ray_angles(cfg.n_rays)


def lidar_pose(cfg: LidarConfig, ego_pose: tuple[float, float, float]) -> tuple[float, float, float]:
    """World (x_m, y_m, heading_rad) of the scanner on an ego at ``ego_pose``."""
    return mount_pose_world(*ego_pose, cfg.forward_m, cfg.lateral_m, cfg.yaw_rad)


def draw_noise(
    cfg: LidarConfig, rng: np.random.Generator | None, noise: bool
) -> tuple[FloatArray, FloatArray] | None:
    """The draws of one scan's noise, as :func:`cast_scan` takes them: R standard normals then R
    uniforms from ``rng`` (None, nothing drawn, without noise)."""
    if not noise or rng is None:
        return None
    return rng.standard_normal(cfg.n_rays), rng.random(cfg.n_rays)


def cast_scan(
    cfg: LidarConfig,
    ego_pose: tuple[float, float, float],
    edges: FloatArray,
    edge_owner: NDArray[np.int64],
    rng: np.random.Generator | None,
    noise: bool,
    draws: tuple[FloatArray, FloatArray] | None = None,
) -> Scan:
    """Cast one scan from the LiDAR on an ego at ``ego_pose`` against world segments.

    Args:
        edges: (E, 2, 2) world segments (building edges and other vehicles' outlines, not the ego's).
        edge_owner: (E,) owner label per segment (vehicle index or :data:`OWNER_BUILDING`).
        rng: sensor generator; used only when ``noise`` (R normals then R uniforms, always both).
        noise: add range noise and dropouts.
        draws: the scan's noise draws already taken with :func:`draw_noise` (then ``rng`` is not used).
    """
    pose = lidar_pose(cfg, ego_pose)
    ang = ray_angles(cfg)
    # ray directions by rotating the cached ray-angle table (within an ulp of cos/sin of the sum)
    cos_a, sin_a = ray_trig(len(ang))
    ch, sh = math.cos(pose[2]), math.sin(pose[2])
    trig = (cos_a * ch - sin_a * sh, sin_a * ch + cos_a * sh)
    r, idx = cast_scan_rays(np.array(pose[:2]), pose[2], ang, edges, cfg.max_range_m, trig)
    if draws is None:
        draws = draw_noise(cfg, rng, noise)
    normals, uniforms = draws if draws is not None else (_EMPTY, _EMPTY)
    ranges, owner = kernels.scan_returns(
        r,
        idx,
        np.ascontiguousarray(edge_owner, dtype=np.int64),
        normals,
        uniforms,
        cfg.range_noise_floor_m,
        cfg.range_noise_frac,
        cfg.dropout,
        cfg.min_range_m,
        cfg.max_range_m,
        OWNER_NONE,
    )
    return Scan(ang, ranges, owner, pose)


_EMPTY = np.zeros(0)


@dataclass(frozen=True)
class Segmentation:
    """A segmented scan as arrays (what :func:`segment` turns into :class:`Cluster` objects).

    Attributes:
        valid: (V,) ray indices of the returns, in ray order.
        points: (V, 2) their points in the LiDAR frame.
        order, starts, lens: group g is ``valid[order[(starts[g] + k) % V]]`` for ``k < lens[g]``
            (see :func:`sensors.kernels.segment_scan`; length 0: a single return adopted by a neighbour).
    """

    valid: NDArray[np.int64]
    points: FloatArray
    order: NDArray[np.int64]
    starts: NDArray[np.int64]
    lens: NDArray[np.int64]

    def members(self, g: int) -> NDArray[np.int64]:
        """Indices into ``valid`` / ``points`` of group ``g``, in scan order."""
        start, size, nv = int(self.starts[g]), int(self.lens[g]), len(self.valid)
        if start + size > nv:
            return self.order[(start + np.arange(size)) % nv]
        return self.order[start : start + size]

    def cluster(self, scan: Scan, cfg: LidarConfig, g: int) -> Cluster:
        """Group ``g`` as a :class:`Cluster` (with its truncation flags)."""
        r = scan.ranges_m
        n = len(r)
        m = self.members(g)
        rays = self.valid[m]
        first, last = int(rays[0]), int(rays[-1])
        before, after = float(r[(first - 1) % n]), float(r[(last + 1) % n])
        return Cluster(
            rays=rays,
            points=self.points[m],
            start_truncated=math.isfinite(before) and before < float(r[first]) - cfg.cluster_gap_m,
            end_truncated=math.isfinite(after) and after < float(r[last]) - cfg.cluster_gap_m,
        )


def segment_arrays(scan: Scan, cfg: LidarConfig) -> Segmentation:
    """Breaks and groups of a scan (see the module docstring) from :func:`sensors.kernels.segment_scan`;
    a single return between two groups joins the cluster on the directly adjacent ray when within
    ``orphan_gap_m`` (a box side seen at grazing incidence returns sparse points far apart, the last one
    often alone; without it the rectangle fit would not know the side is there)."""
    r = scan.ranges_m
    cos_a, sin_a = ray_trig(len(r))
    valid, px, py = kernels.scan_points(r, cos_a, sin_a)
    pts = np.column_stack([px, py])
    if len(valid) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Segmentation(valid, pts, empty, empty, empty)
    order, starts, lens = kernels.segment_scan(
        r, valid, px, py, cfg.cluster_gap_m, cfg.cluster_gap_factor, cfg.max_missing_rays, cfg.orphan_gap_m
    )
    return Segmentation(valid, pts, order, starts, lens)


def cast_segmented(
    cfg: LidarConfig,
    ego_pose: tuple[float, float, float],
    edges: FloatArray,
    edge_owner: NDArray[np.int64],
    draws: tuple[FloatArray, FloatArray] | None,
) -> tuple[Scan, Segmentation]:
    """``(cast_scan(...), segment_arrays(that scan))`` in one compiled call
    (:func:`sensors.kernels.scan_segmented`), equal to them bit for bit (tested): the per-frame path
    of the pipeline, where the separate calls' overhead outweighed their work. ``draws``: the scan's
    noise (:func:`draw_noise`), None without noise."""
    pose = lidar_pose(cfg, ego_pose)
    ang = ray_angles(cfg)
    cos_a, sin_a = ray_trig(len(ang))
    normals, uniforms = draws if draws is not None else (_EMPTY, _EMPTY)
    ranges, owner, valid, pts, order, starts, lens = kernels.scan_segmented(
        pose[0],
        pose[1],
        pose[2],
        math.cos(pose[2]),
        math.sin(pose[2]),
        cos_a,
        sin_a,
        np.ascontiguousarray(edges, dtype=np.float64).reshape(-1, 2, 2),
        np.ascontiguousarray(edge_owner, dtype=np.int64),
        normals,
        uniforms,
        (cfg.range_noise_floor_m, cfg.range_noise_frac, cfg.dropout, cfg.min_range_m, cfg.max_range_m),
        OWNER_NONE,
        (cfg.cluster_gap_m, cfg.cluster_gap_factor, cfg.max_missing_rays, cfg.orphan_gap_m),
    )
    return Scan(ang, ranges, owner, pose), Segmentation(valid, pts, order, starts, lens)


def segment(scan: Scan, cfg: LidarConfig) -> list[Cluster]:
    """Split a scan into clusters (see :func:`segment_arrays`), dropping those under
    ``min_cluster_points``."""
    seg = segment_arrays(scan, cfg)
    return [
        seg.cluster(scan, cfg, g)
        for g, size in enumerate(seg.lens.tolist())
        if size >= cfg.min_cluster_points and size > 0
    ]


class Lidar:
    """The LiDAR sensor: :func:`cast_scan` then :func:`segment` with one config."""

    def __init__(self, cfg: LidarConfig) -> None:
        self.cfg = cfg

    def scan(
        self,
        ego_pose: tuple[float, float, float],
        edges: FloatArray,
        edge_owner: NDArray[np.int64],
        rng: np.random.Generator | None,
        noise: bool,
        draws: tuple[FloatArray, FloatArray] | None = None,
    ) -> Scan:
        """One scan (see :func:`cast_scan`)."""
        return cast_scan(self.cfg, ego_pose, edges, edge_owner, rng, noise, draws)

    def clusters(self, scan: Scan) -> list[Cluster]:
        """Segment a scan (see :func:`segment`)."""
        return segment(scan, self.cfg)


def target_status(
    cfg: LidarConfig,
    ego_pose: tuple[float, float, float],
    target_corners: FloatArray,
    target: int,
    edges: FloatArray,
    edge_owner: NDArray[np.int64],
    min_points: int,
) -> str:
    """``lidar_status`` of one target (:data:`core.tables.LIDAR_STATUSES`) from the noise-free scan
    geometry, without casting the whole scan: only the rays pointing into the target's angular
    sector are cast (:func:`sensors.kernels.lidar_status_code`), against the target's outline (4, 2) and the
    occluders ``edges`` (E, 2, 2) with ``edge_owner`` (E,) (:data:`OWNER_BUILDING` or a vehicle index;
    the target's own edges, owner ``target``, are skipped).

    Of the rays that would hit the target within ``[min_range_m, max_range_m]`` (candidates):
    ``detected`` when at least ``min_points`` of them reach it; otherwise, by the first reason that
    leaves fewer than ``min_points``: buildings in the way (``occluded_building``), vehicles in the way
    (``occluded_vehicle``), or a target in sight that few rays hit (``too_few_points``);
    ``out_of_range`` when all of its outline lies beyond range. Dropouts
    and range noise are left out: the status says what the geometry allows.
    """
    corners = np.ascontiguousarray(target_corners, dtype=np.float64).reshape(4, 2)
    ex, ey, eh = ego_pose
    code = kernels.lidar_status_code(
        ex, ey, eh, cfg.forward_m, cfg.lateral_m, cfg.yaw_rad, corners, edges, edge_owner, target,
        OWNER_BUILDING, cfg.n_rays, cfg.min_range_m, cfg.max_range_m, int(min_points),
    )  # fmt: skip
    return LIDAR_STATUSES[int(code)]
