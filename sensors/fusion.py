"""Eq. (11) fusion: per (ego, target) track, pick the feature source and derive relative motion.

Mode per frame: ``ego`` when the camera detected the target and the detection is associated with a
LiDAR cluster, or the pipeline holds the track on its LiDAR cluster through a camera miss
(``sensors.fusion.camera_hold_s``; features = the cluster's fitted centre); else ``coop`` when a V2V
message no older than ``max_age_s`` is held (features = eqs. 5-7 of the extrapolated message); else
``none`` (NaN features).

Relative motion, one meaning for every source (ARCHITECTURE.md): with b(t) the target body centre in
the ego body frame of frame t, Δb = b(t) - b(t-1), ``v = |Δb| / Δt`` and ``psi = atan2(-Δb_y, Δb_x)``
(direction the target moves as seen from the ego, positive to the ego's right like theta;
:func:`sensors.geometry.relative_motion_xy`). This fixes
the paper's eq. 4 / eq. 8 argument swap. psi is the direction of a displacement, always in (-pi, pi].

Which b(t-1) each source differences against, so that one bad or stale position never leaks into the
motion of another source:

* ``coop``: both ends come from the *current* message: b(t) and b(t-1) are the message carried to the
  two frame times (``coop_prev_b``, put in the ego's pose of the previous frame, which the ego knows).
  So ``coop_psi/v`` do not depend on what the previous frame's source was, nor on an older message; they
  exist whenever a previous frame of the track exists (NaN only on the track's first frame).
* ``ego``: the previous frame's LiDAR centre when that frame was ``ego`` too; otherwise the cooperative
  estimate of the previous position (``coop_prev_b``) when a message is held; otherwise NaN.

Ground truth uses true centres on consecutive frames of the pair.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from sightline.core.tables import Mode
from sightline.sensors.geometry import range_bearing_xy, relative_motion_xy


def polar_to_b(d_m: float, theta_rad: float) -> tuple[float, float]:
    """Inverse of eq. (7): (d, theta) -> (b_x, b_y) with theta positive to the right."""
    return d_m * math.cos(theta_rad), -d_m * math.sin(theta_rad)


@dataclass
class PairTrack:
    """Previous-frame state of one (ego, target) pair."""

    time_s: float = math.nan
    mode: str = Mode.NONE
    fused_b: tuple[float, float] | None = None
    coop_b: tuple[float, float] | None = None
    gt_b: tuple[float, float] | None = None


class Fused(NamedTuple):
    """Fused output of one pair-frame (see the module docstring)."""

    mode: str
    d_m: float
    theta_rad: float
    psi_rad: float
    v_mps: float
    coop_psi_rad: float
    coop_v_mps: float
    gt_psi_rad: float
    gt_v_mps: float


class Fusion:
    """Holds one :class:`PairTrack` per ordered pair and fuses each new frame."""

    def __init__(self) -> None:
        self.tracks: dict[tuple[str, str], PairTrack] = {}

    def reset(self, ego_id: str, target_id: str) -> None:
        """Forget a pair (e.g. one vehicle left the simulation)."""
        self.tracks.pop((ego_id, target_id), None)

    def update(
        self,
        ego_id: str,
        target_id: str,
        time_s: float,
        ego_b: tuple[float, float] | None,
        coop_b: tuple[float, float] | None,
        gt_b: tuple[float, float],
        coop_prev_b: tuple[float, float] | None = None,
    ) -> Fused:
        """Fuse one frame: ``ego_b`` is the associated LiDAR centre (None unless ``ego`` is possible),
        ``coop_b`` the fresh cooperative centre (None unless ``coop`` is possible), ``gt_b`` the truth,
        ``coop_prev_b`` the same message carried to the previous frame (see the module docstring; when
        None, cooperative motion differences the previous frame's cooperative centre instead)."""
        key = (ego_id, target_id)
        tr = self.tracks.get(key)
        if tr is None:
            tr = self.tracks[key] = PairTrack()
        last_s = tr.time_s
        dt = time_s - last_s if math.isfinite(last_s) else math.nan
        if coop_b is None:
            coop_prev_b = None
        elif coop_prev_b is None or not (math.isfinite(coop_prev_b[0]) and math.isfinite(coop_prev_b[1])):
            coop_prev_b = tr.coop_b
        if ego_b is not None:
            mode, b = Mode.EGO, ego_b
            prev_b = tr.fused_b if tr.mode == Mode.EGO else coop_prev_b
        elif coop_b is not None:
            mode, b, prev_b = Mode.COOP, coop_b, coop_prev_b
        else:
            mode, b, prev_b = Mode.NONE, None, None
        psi, v = relative_motion_xy(prev_b, b, dt)
        cpsi, cv = relative_motion_xy(coop_prev_b, coop_b, dt)
        gpsi, gv = relative_motion_xy(tr.gt_b, gt_b, dt)
        d, th = range_bearing_xy(*b) if b is not None else (math.nan, math.nan)
        tr.time_s, tr.mode, tr.fused_b, tr.coop_b, tr.gt_b = time_s, mode, b, coop_b, gt_b
        return Fused(mode, d, th, psi, v, cpsi, cv, gpsi, gv)
