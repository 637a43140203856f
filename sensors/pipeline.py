"""The object ``cosim`` drives: V2V on sim steps (realistic channel) and frames, camera + LiDAR +
association + fusion every frame.

Per frame and ego, the work is shared by all its targets: building edges near the ego are selected
once, one LiDAR scan is cast against them and every other vehicle's outline, segmented, and every
vehicle-sized cluster near a camera detection that does not lie on a mapped building outline is
box-fitted; each target then gets a camera observation (occluded by buildings and vehicles other than
ego and target) and all detections are associated jointly. A match is kept as an association only if
its box fit is trustworthy (at least ``min_fit_points`` points and, with noise off, a centre ambiguity
within ``max_centre_ambiguity_m``, see :class:`~sensors.config.AssociationConfig`); otherwise the
frame falls back to ``coop``.

Each ego's camera geometry (a fisheye rig: :mod:`sensors.ego_camera`; other rigs through
:class:`~sensors.camera.CameraRig`) and its whole LiDAR side (:mod:`sensors.ego_lidar`) run as one
compiled call each, with the results of the separate functions they stand for; the detector's draws,
fusion, V2V and the rows stay in Python.

Track maintenance (``sensors.fusion.camera_hold_s``): a target the camera misses whose track was in
``ego`` mode on the previous frame, with a camera association at most that long ago, is looked for
in the LiDAR scan at its predicted position (the last fix moved on by its world velocity, put in the
ego's current pose) and gated like a camera detection; a trustworthy match keeps the frame ``ego``
(``cam_detected`` False, ``associated`` False).

Randomness: ``sensor_rng`` feeds the camera noise (nothing is drawn when ``sensors.noise`` is False) and,
once at construction, the key of the LiDAR noise: the scan of frame f and ego k draws from the
counter-based Philox generator with that key and the counter set to (0, 0, f, k) (a scan takes a few
hundred counter steps of the lowest word, so the scans' streams never overlap); a scan costs draws only
when it is cast, and casting one (or not) changes no other draw. ``v2v_rng`` feeds the equipment draw,
broadcast phases and channel (see :class:`~sensors.v2v.V2VNetwork`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.core.tables import LIDAR_STATUSES, PIPELINE_ROW_KEYS
from sightline.sensors import kernels
from sightline.sensors.association import associate_arrays
from sightline.sensors.camera import CameraDetection, CameraRig, box_points_from_footprint, fov_polygon
from sightline.sensors.config import SensorsConfig, V2VConfig
from sightline.sensors.ego_camera import FisheyeRigChain, rig_is_fisheye
from sightline.sensors.ego_lidar import LidarChain
from sightline.sensors.errors import GeometryError
from sightline.sensors.fusion import Fusion, polar_to_b
from sightline.sensors.geometry import (
    FloatArray,
    Footprints,
    ego_to_world_xy,
    range_bearing_xy,
    segment_point_distance,
    world_to_ego_xy,
)
from sightline.sensors.lidar import (
    OWNER_BUILDING,
    Lidar,
    Scan,
    Segmentation,
    cast_segmented,
)
from sightline.sensors.snapshot import Snapshot
from sightline.sensors.v2v import V2VNetwork

_Occluders = tuple[FloatArray, np.ndarray, FloatArray]
""":func:`world_edges`' result: edges, owners, vehicle corners."""


class _LazyEdges:
    """:func:`world_edges` of one ego, computed on first use (frames without a visible target skip it)."""

    def __init__(
        self, snap: Snapshot, footprints: Footprints, ego: int, radius_m: float, corners: FloatArray
    ):
        self._args = (snap, footprints, ego, radius_m, corners)
        self._value: _Occluders | None = None

    def get(self) -> _Occluders:
        if self._value is None:
            self._value = world_edges(*self._args)
        return self._value


class _Fix(NamedTuple):
    """The last ``ego``-mode position of one (ego, target) track, for track maintenance (a named tuple:
    one is made per row)."""

    time_s: float
    x_m: float
    y_m: float
    """World position of the fused target centre."""
    vx_mps: float
    vy_mps: float
    """World velocity from the two last consecutive fixes (NaN after the first)."""
    camera_time_s: float
    """Time of the last frame whose fix came from a camera detection associated with LiDAR."""


@dataclass(frozen=True)
class _FrameView:
    """What every ego of one :meth:`SensorPipeline.on_frame` call shares, computed once per frame."""

    snap: Snapshot
    frame: int
    poses: list[tuple[float, float, float]]
    """(x_m, y_m, heading_rad) of every vehicle, in snapshot order."""
    half_diag: list[float]
    """Half the footprint diagonal of every vehicle (the camera precheck's radius; empty when the rig's
    compiled chain, :mod:`sensors.ego_camera`, computes it itself)."""
    corners: FloatArray
    """Every vehicle's footprint corners (N, 4, 2) (:meth:`~sensors.snapshot.Snapshot.corners`)."""
    fit_size: tuple[float, float]
    """(length_m, width_m) the LiDAR box fit assumes: the medians over the vehicles present."""


_PendingScan = tuple[tuple[float, float, float], "_Occluders | _LazyEdges", tuple[int, int] | None]
"""What casting a scan later needs: ego pose, occluders (maybe not computed yet) and the spawn key of
its noise (None without noise)."""

_NO_DRAWS = np.zeros(0)
"""The LiDAR noise draws of a scan without noise (none)."""
_NO_NEAR = np.zeros((0, 2))
"""No detection to look for in the LiDAR scan (then none is cast)."""

ROW_KEYS: tuple[str, ...] = PIPELINE_ROW_KEYS
"""Keys of every :meth:`SensorPipeline.on_frame` row, in column order
(:data:`core.tables.PIPELINE_ROW_KEYS`; :meth:`SensorPipeline._row` writes them in this order)."""


def _median(values: list[float]) -> float:
    """``statistics.median`` (the same arithmetic: the middle value, or the mean of the two middle
    ones), without its generality's cost in the per-frame loop; NaN for no values (a frame without
    vehicles, which has no pair to fit either)."""
    data = sorted(values)
    n = len(data)
    if n == 0:
        return math.nan
    if n % 2 == 1:
        return data[n // 2]
    return (data[n // 2 - 1] + data[n // 2]) / 2


def ego_pose(snap: Snapshot, k: int) -> tuple[float, float, float]:
    """(x_m, y_m, heading_rad) of vehicle index ``k``."""
    return float(snap.x_m[k]), float(snap.y_m[k]), float(snap.heading_rad[k])


CULL_MIN_EDGES = 64
"""Below this many building edges, :func:`nearby_building_edges` returns them all: culling would cost
more than the few far edges do (the sensors ignore what lies beyond their range either way)."""


def nearby_building_edges(footprints: Footprints, point: FloatArray, radius_m: float) -> FloatArray:
    """Building edges (E', 2, 2) within ``radius_m`` of ``point`` (the only ones a sensor can hit), or
    all of them when there are fewer than :data:`CULL_MIN_EDGES`."""
    e = footprints.edges
    if len(e) < CULL_MIN_EDGES:
        return e
    return e[segment_point_distance(e, point) <= radius_m]


def world_edges(
    snap: Snapshot, footprints: Footprints, ego: int, radius_m: float, corners: FloatArray | None = None
) -> tuple[FloatArray, np.ndarray, FloatArray]:
    """Occluders around vehicle ``ego``: (edges (E, 2, 2), owner (E,), vehicle corners (N, 4, 2)).

    Edges are nearby building edges (owner ``OWNER_BUILDING``) then the outlines of every vehicle but
    ``ego`` (owner = vehicle index). Vehicle outlines are not range-culled (few). ``corners``: the
    snapshot's :meth:`~sensors.snapshot.Snapshot.corners` if already computed.
    """
    corners = snap.corners() if corners is None else corners
    b = nearby_building_edges(footprints, np.array([snap.x_m[ego], snap.y_m[ego]]), radius_m)
    edges, owner = kernels.occluder_edges(b, corners, ego, OWNER_BUILDING)
    return edges, owner, corners


def scan_world(
    sensors: SensorsConfig, snap: Snapshot, ego_id: str, footprints: Footprints
) -> tuple[FloatArray, np.ndarray]:
    """Noise-free LiDAR hit points of ``ego_id`` in world coordinates (K, 2) and their owners (K,) (for the
    renderer: vehicle index or ``OWNER_BUILDING``)."""
    k = snap.index(ego_id)
    edges, owner, _ = world_edges(snap, footprints, k, sensors.lidar.max_range_m + 1.0)
    scan = Lidar(sensors.lidar).scan(ego_pose(snap, k), edges, owner, None, False)
    ok = np.isfinite(scan.ranges_m)
    return scan.points_world(), scan.owner[ok]


def camera_fov(sensors: SensorsConfig, snap: Snapshot, ego_id: str) -> list[FloatArray]:
    """World polygons (K, 2) of ``ego_id``'s cameras' fields of view, one per camera (for the renderer)."""
    pose = ego_pose(snap, snap.index(ego_id))
    return [fov_polygon(cam, pose) for cam in sensors.cameras]


class SensorPipeline:
    """Synthetic sensing for one run. Call :meth:`on_sim_step` every sim step and :meth:`on_frame` every
    sensor frame (after that step's ``on_sim_step``; ``on_frame`` also advances V2V itself if it was not
    called for this time, so calling both is safe and idempotent)."""

    def __init__(
        self,
        sensors: SensorsConfig,
        v2v: V2VConfig,
        footprints: Footprints,
        vehicle_ids: Sequence[str],
        sensor_rng: np.random.Generator,
        v2v_rng: np.random.Generator,
    ) -> None:
        self.sensors = sensors
        self.footprints = footprints
        self.vehicle_ids = tuple(vehicle_ids)
        self.sensor_rng = sensor_rng
        self._lidar_bits = np.random.Philox(key=int(sensor_rng.integers(2**63)) if sensors.noise else 0)
        self._lidar_rng = np.random.Generator(self._lidar_bits)
        self._lidar_state = self._lidar_bits.state
        self._ego_key = {vid: k for k, vid in enumerate(self.vehicle_ids)}
        self.rig = CameraRig(sensors.cameras)
        self._fisheye = (
            FisheyeRigChain(sensors.cameras, sensors.noise) if rig_is_fisheye(sensors.cameras) else None
        )
        self.network = V2VNetwork(v2v, footprints, self.vehicle_ids, v2v_rng, ideal=not sensors.noise)
        self.fusion = Fusion()
        self._radius_m = max(sensors.max_camera_range_m, sensors.lidar.max_range_m) + 1.0
        self._scans: dict[str, _PendingScan] = {}
        self._cast: dict[str, tuple[Scan, Segmentation]] = {}
        """This frame's scans (and segmentations) cast so far, by ego; the others are pending."""
        self._prev_pose: dict[str, tuple[float, tuple[float, float, float]]] = {}
        self._pose_now: dict[str, tuple[float, tuple[float, float, float]]] = {}
        self._last_ids: tuple[str, ...] = ()
        self._receivers: dict[str, bool] = {}
        self._max_age_s = sensors.fusion.max_age_s
        self._hold_s = sensors.fusion.camera_hold_s
        self._fixes: dict[tuple[str, str], _Fix] = {}
        self._equipped = self.network.equipped
        self._lidar = LidarChain(sensors)

    @property
    def last_scans(self) -> dict[str, Scan]:
        """Each ego's LiDAR scan of the last frame (cast here if the frame did not need it)."""
        return {vid: self._scan(vid) for vid in self._scans}

    def _scan(self, ego_id: str) -> Scan:
        return self._segmented(ego_id)[0]

    def _segmented(self, ego_id: str) -> tuple[Scan, Segmentation]:
        """The ego's scan of this frame and its segmentation, cast on first use."""
        done = self._cast.get(ego_id)
        if done is not None:
            return done
        pose, occluders, seed_key = self._scans[ego_id]
        edges, owner, _ = occluders.get() if isinstance(occluders, _LazyEdges) else occluders
        draws = None
        if seed_key is not None:
            draws = self._lidar_draws(*seed_key)
        done = cast_segmented(self.sensors.lidar, pose, edges, owner, draws)
        self._cast[ego_id] = done
        return done

    @property
    def equipped(self) -> dict[str, bool]:
        """V2V equipment per vehicle id, drawn once in ``__init__`` from ``v2v_rng``."""
        return dict(self.network.equipped)

    @property
    def uses_sim_steps(self) -> bool:
        """Whether :meth:`on_sim_step` ever has work (the realistic V2V channel); False: frames only."""
        return not self.network.channel.ideal

    def needs_step(self, time_s: float, present: Sequence[str]) -> bool:
        """Whether :meth:`on_sim_step` at ``time_s`` (vehicles ``present``) has work to do; the caller may
        skip the snapshot and the call otherwise (see :meth:`~sensors.v2v.V2VNetwork.due`)."""
        return self.network.due(time_s, present)

    def on_sim_step(self, snap: Snapshot) -> None:
        """V2V broadcast schedule, channel and deliveries up to ``snap.time_s``."""
        self.network.step(snap)

    def on_frame(self, snap: Snapshot, frame: int) -> list[dict[str, object]]:
        """One row per ordered (ego, target) pair of distinct tracked vehicles in ``snap`` (its first
        ``n_tracked``; the others, parked and waiting vehicles, only hide) (keys
        :data:`ROW_KEYS`; floats NaN when missing). ``frame``: the frame index (>= 0; keys the LiDAR
        noise, named in errors)."""
        self.network.frame(snap)
        ids = snap.ids
        present = set(ids)
        if len(present) != len(ids):
            raise GeometryError(f"frame {frame}: duplicate vehicle ids in snapshot {ids}")
        if ids != self._last_ids:  # a vehicle left: forget its tracks and poses
            self._forget_absent(present)
            self._last_ids = ids
        self._prev_pose = self._pose_now
        poses = list(zip(snap.x_m.tolist(), snap.y_m.tolist(), snap.heading_rad.tolist(), strict=True))
        self._pose_now = {vid: (snap.time_s, poses[k]) for k, vid in enumerate(ids)}
        lengths, widths = snap.length_m.tolist(), snap.width_m.tolist()
        n_tracked = snap.n_tracked
        half_diag = []
        if self._fisheye is None:
            half_diag = [0.5 * math.hypot(ln, w) for ln, w in zip(lengths, widths, strict=True)]
        view = _FrameView(
            snap,
            frame,
            poses,
            half_diag,
            snap.corners(),  # every status needs the footprints
            (_median(lengths[:n_tracked]), _median(widths[:n_tracked])),
        )
        rows: list[dict[str, object]] = []
        for i in range(n_tracked):
            rows.extend(self._ego_rows(view, i))
        return rows

    def _forget_absent(self, present: set[str]) -> None:
        """Drop the tracks, poses and fixes of vehicles no longer ``present``."""
        for key in list(self.fusion.tracks):
            if key[0] not in present or key[1] not in present:
                self.fusion.reset(*key)
        self._pose_now = {k: v for k, v in self._pose_now.items() if k in present}
        self._fixes = {k: v for k, v in self._fixes.items() if k[0] in present and k[1] in present}

    def _ego_rows(self, view: _FrameView, i: int) -> list[dict[str, object]]:
        """The rows of ego ``i`` (one per other vehicle): camera detections, then its LiDAR side in one
        compiled call (:mod:`sensors.ego_lidar`: the scan is cast only if a detection or a held track
        needs it) and each target's fused row."""
        snap = view.snap
        ego_id = snap.ids[i]
        targets = [j for j in range(snap.n_tracked) if j != i]
        if not targets:
            return []
        pose = view.poses[i]
        building = self.footprints.edges
        if len(building) >= CULL_MIN_EDGES:
            building = nearby_building_edges(self.footprints, np.array(pose[:2]), self._radius_m)
        built: _Occluders | None = None
        if self._fisheye is not None:
            dets = self._fisheye.detect(
                i,
                snap.n_tracked,
                (snap.x_m, snap.y_m, snap.heading_rad),
                view.corners,
                snap.length_m,
                snap.width_m,
                snap.height_m,
                building,
                self.sensor_rng,
            )
        else:
            dets, built = self._camera_detections(view, i, targets)
        occluders: _Occluders | _LazyEdges = (
            built if built is not None else _LazyEdges(snap, self.footprints, i, self._radius_m, view.corners)
        )
        noise_key = (view.frame, self._ego_key.get(ego_id, len(self._ego_key) + i))
        self._scans[ego_id] = (pose, occluders, noise_key if self.sensors.noise else None)
        self._cast.pop(ego_id, None)
        # camera detections, then the predicted positions of held tracks the camera missed
        detected = [n for n, d in enumerate(dets) if d.detected]
        near = [(dets[n].d_m, dets[n].theta_rad) for n in detected]
        if self._hold_s > 0.0:
            for n, j in enumerate(targets):
                if not dets[n].detected:
                    hint = self._predicted(ego_id, snap.ids[j], snap.time_s, pose)
                    if hint is not None:
                        near.append(hint)
                        detected.append(n)
        normals = uniforms = _NO_DRAWS
        if near and self.sensors.noise:
            normals, uniforms = self._lidar_draws(*noise_key)
        status, match, cands = self._lidar(
            i,
            snap.n_tracked,
            pose,
            building,
            view.corners,
            np.array(near, dtype=np.float64) if near else _NO_NEAR,
            normals,
            uniforms,
            *view.fit_size,
        )
        found = cands.tolist()  # [points, b_x, b_y, d_m, theta_rad, ambiguity_m] per candidate
        picks = match.tolist()
        if len(picks) > 1 and found:
            a = self.sensors.association
            picks = [
                -1 if m is None or not self._accept(int(found[m][0]), found[m][5]) else m
                for m in associate_arrays(np.array(near, dtype=np.float64), cands[:, 3:5], a)
            ]
        assoc = {n: m for n, m in zip(detected, picks, strict=True) if m >= 0}
        codes = status.tolist()
        rows = []
        for n, j in enumerate(targets):
            m = assoc.get(n)
            lidar = None if m is None else found[m]
            rows.append(self._row(snap, view.poses, i, j, dets[n], lidar, LIDAR_STATUSES[codes[j]]))
        return rows

    def _lidar_draws(self, frame: int, ego: int) -> tuple[FloatArray, FloatArray]:
        """The LiDAR noise of frame ``frame`` and ego key ``ego`` (see the module docstring)."""
        state = self._lidar_state
        state["state"]["counter"] = np.array([0, 0, frame, ego], dtype=np.uint64)
        self._lidar_bits.state = state  # also clears the generator's buffered words
        n_rays = self.sensors.lidar.n_rays  # as sensors.lidar.draw_noise draws them
        return self._lidar_rng.standard_normal(n_rays), self._lidar_rng.random(n_rays)

    def _camera_detections(
        self, view: _FrameView, i: int, targets: list[int]
    ) -> tuple[list[CameraDetection], _Occluders | None]:
        """Ego ``i``'s camera detection of each of ``targets``, and the occluders if any target needed
        them (None when every target failed the rig's cheap precheck)."""
        snap, pose = view.snap, view.poses[i]
        built: _Occluders | None = None
        dets = []
        for j in targets:
            pre = self.rig.precheck(pose, view.poses[j][0], view.poses[j][1], view.half_diag[j])
            if all(pre):
                dets.append(self.rig.unseen(pose, view.corners[j], pre))
                continue
            if built is None:
                built = world_edges(snap, self.footprints, i, self._radius_m, view.corners)
            edges, owner, corners = built
            n_b = len(edges) - 4 * (len(corners) - 1)  # buildings first, then the other vehicles'
            occ = edges[: len(edges) - 4] if len(corners) == 2 else edges[owner != j]
            box3d = box_points_from_footprint(corners[j], float(snap.height_m[j]))
            noise = self.sensors.noise
            dets.append(self.rig.observe(pose, box3d, corners[j], occ, self.sensor_rng, noise, pre, n_b))
        return dets, built

    def _predicted(
        self, ego_id: str, target_id: str, time_s: float, pose: tuple[float, float, float]
    ) -> tuple[float, float] | None:
        """(d_m, theta_rad) where a held track's target should be now in the ego frame of ``pose``, or
        None when the track is not held (no ``ego`` fix on the previous frame, or its last camera
        association is more than ``camera_hold_s`` ago)."""
        fix = self._fixes.get((ego_id, target_id))
        if fix is None or time_s - fix.camera_time_s > self._hold_s + 1e-9:
            return None
        dt = time_s - fix.time_s
        x, y = fix.x_m, fix.y_m
        if math.isfinite(fix.vx_mps):
            x, y = x + fix.vx_mps * dt, y + fix.vy_mps * dt
        return range_bearing_xy(*world_to_ego_xy(*pose, x, y))

    def _keep_fix(
        self,
        key: tuple[str, str],
        time_s: float,
        pose: tuple[float, float, float],
        ego_b: tuple[float, float] | None,
        camera: bool,
        previous_time_s: float,
    ) -> None:
        """Record the ``ego`` fix of this frame (or forget the track's fix when there is none)."""
        if ego_b is None:
            self._fixes.pop(key, None)
            return
        x, y = ego_to_world_xy(*pose, *ego_b)
        old = self._fixes.get(key)
        vx = vy = math.nan
        if old is not None and abs(old.time_s - previous_time_s) <= 1e-9 and time_s > old.time_s:
            vx, vy = (x - old.x_m) / (time_s - old.time_s), (y - old.y_m) / (time_s - old.time_s)
        camera_time = time_s if camera else (old.camera_time_s if old is not None else -math.inf)
        self._fixes[key] = _Fix(time_s, x, y, vx, vy, camera_time)

    def _can_receive(self, vehicle_id: str) -> bool:
        """:meth:`~sensors.v2v.V2VNetwork.can_receive`, looked up once per vehicle."""
        rx = self._receivers.get(vehicle_id)
        if rx is None:
            rx = self._receivers[vehicle_id] = self.network.can_receive(vehicle_id)
        return rx

    def _accept(self, points: int, ambiguity_m: float) -> bool:
        """Whether a matched candidate's box fit (``points`` in its cluster) is good enough to be an
        association (see :class:`~sensors.config.AssociationConfig`); a refused match leaves the
        detection unassociated, it does not pass to another cluster (one detection: the same test runs
        compiled, :func:`sensors.ego_lidar.accepted`)."""
        a = self.sensors.association
        if points < a.min_fit_points:
            return False
        return self.sensors.noise or ambiguity_m <= a.max_centre_ambiguity_m

    def _row(
        self,
        snap: Snapshot,
        poses: list[tuple[float, float, float]],
        i: int,
        j: int,
        det: CameraDetection,
        lidar: list[float] | None,
        lidar_status: str,
    ) -> dict[str, object]:
        """The row of ego ``i`` and target ``j``: ``lidar`` the associated candidate (a row of
        :data:`sensors.ego_lidar.LidarMatches`' candidates) or None."""
        ego_id, tgt_id = snap.ids[i], snap.ids[j]
        time_s = snap.time_s
        pose = poses[i]
        # the ego's pose at the pair's previous frame, to carry the message back to that frame
        prev = self._prev_pose.get(ego_id)
        track = self.fusion.tracks.get((ego_id, tgt_id))
        previous_time_s = track.time_s if track is not None else math.nan
        if prev is None or track is None or abs(prev[0] - track.time_s) > 1e-9:
            prev = None
        nan = math.nan
        coop_b = coop_prev_b = None
        received, age_s, coop_d, coop_th = False, nan, nan, nan
        if self._can_receive(ego_id):
            coop = self.network.observe(snap, ego_id, tgt_id, self._max_age_s, prev, pose)
            received, age_s, coop_d, coop_th = bool(coop.received_new), coop.age_s, coop.d_m, coop.theta_rad
            if math.isfinite(coop_d):
                coop_b, coop_prev_b = coop.centre_ego, coop.previous_centre_ego
        ego_b = None
        lidar_points, lidar_d, lidar_th = 0, nan, nan
        if lidar is not None:
            points, bx, by, lidar_d, lidar_th, _ = lidar
            lidar_points, ego_b = int(points), (bx, by)
        tgt = poses[j]
        gbx, gby = world_to_ego_xy(*pose, tgt[0], tgt[1])
        fused = self.fusion.update(ego_id, tgt_id, time_s, ego_b, coop_b, (gbx, gby), coop_prev_b)
        detected = det.detected
        if self._hold_s > 0.0:
            self._keep_fix((ego_id, tgt_id), time_s, pose, ego_b, detected, previous_time_s)
        x1, y1, x2, y2 = det.bbox_px
        return {
            "ego_id": ego_id,
            "target_id": tgt_id,
            "cam_detected": detected,
            "cam_status": det.status,
            "cam_index": det.camera,
            "cam_x1_px": x1,
            "cam_y1_px": y1,
            "cam_x2_px": x2,
            "cam_y2_px": y2,
            "cam_d_m": det.d_m,
            "cam_theta_rad": det.theta_rad,
            "lidar_points": lidar_points,
            "lidar_status": lidar_status,
            "lidar_d_m": lidar_d,
            "lidar_theta_rad": lidar_th,
            "associated": lidar is not None and detected,
            "v2v_equipped": bool(self._equipped.get(tgt_id, False)),
            "v2v_received": received,
            "v2v_age_s": age_s,
            "coop_d_m": coop_d,
            "coop_theta_rad": coop_th,
            "coop_psi_rad": fused.coop_psi_rad,
            "coop_v_mps": fused.coop_v_mps,
            "mode": fused.mode,
            "d_m": fused.d_m,
            "theta_rad": fused.theta_rad,
            "psi_rad": fused.psi_rad,
            "v_mps": fused.v_mps,
            "gt_d_m": math.hypot(gbx, gby),
            "gt_theta_rad": math.atan2(-gby, gbx),
            "gt_psi_rad": fused.gt_psi_rad,
            "gt_v_mps": fused.gt_v_mps,
        }


__all__ = ["ROW_KEYS", "SensorPipeline", "camera_fov", "polar_to_b", "scan_world", "warm_up"]


def warm_up() -> None:
    """Load the compiled kernels (:func:`sensors.kernels.warm_up`) and run the pipeline once on a tiny
    hand-built scene (a target ahead of the ego, a building beside it, noise on and off), so the call
    signatures a real run uses are loaded too, before anything is timed. Results are discarded."""
    from sightline.sensors import kernels
    from sightline.sensors.config import SensorsConfig, V2VConfig

    kernels.warm_up()
    building = Footprints.from_polygons([[(1.0, 1.0), (3.0, 1.0), (3.0, 2.0), (1.0, 2.0)]])
    for noise in (False, True):
        rngs = np.random.SeedSequence(0).spawn(2)
        pipe = SensorPipeline(
            SensorsConfig(noise=noise),
            V2VConfig(),
            building,
            ("ego", "tgt"),
            np.random.default_rng(rngs[0]),
            np.random.default_rng(rngs[1]),
        )
        for frame in range(2):
            t = 0.1 * frame
            dims = ((QCAR_LENGTH_M,) * 2, (QCAR_WIDTH_M,) * 2, (QCAR_HEIGHT_M,) * 2)
            snap = Snapshot.build(
                t, ("ego", "tgt"), (0.0, 2.0 + t), (0.0, 0.0), (0.0, 0.0), (1.0, 1.0), *dims
            )
            pipe.on_sim_step(snap)
            pipe.on_frame(snap, frame)
