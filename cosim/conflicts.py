"""Surrogate safety measures of a two-vehicle run as SUMO's SSM device defines them.

The definitions follow ``MSDevice_SSM`` (SUMO's SSM device; its documentation lists TTC, DRAC and PET):

- **Conflict area** (:func:`conflict_area`). Crossing: taken from the junction's lane geometry as
  SSM takes it (``MSLink::setRequestInformation`` and ``MSDevice_SSM::classifyEncounter``): on each
  path, the entry is the centre lines' crossing less ``w_lane * (2 / max(sin a, 0.2) - 1) / 2``
  (``w_lane`` the foe lane's width, ``a`` the angle between the two lanes there: the foe lane's border,
  with a margin that grows at shallow angles), plus ``(w_lane - w_foe) / 2``; the area is as long as
  the foe is wide. At a right angle the entry is half the foe's width before the crossing; for a left
  turn against the opposing straight (a of about 45 degrees on the 1/10-scale nets) 0.24 m. A vehicle
  *enters* when its front reaches the area and *leaves* when its rear has passed it. On an internal lane
  that follows an internal junction the entry is no earlier than that lane's start (tjunction's left
  turn). Merging: from the start of the lane both paths end in (SSM ignores the area before the merge
  point) until the rear passes that start; so is a pair of paths that cross on the way but run onto
  a common lane (SSM calls it merging: on helsinki_kamppi, paths joining at a cluster junction).
  Following: both start on one lane; the follower's gap is the leader's rear minus its front while
  both are on their common first lanes.
- **TTC** at a step, with both speeds held constant: following, ``gap / (v_f - v_l)`` when the follower
  is faster; crossing, the vehicle that would enter second (the *follower*; one already inside is the
  leader) collides if it enters before the leader has left, and then TTC is its distance to the entry
  over its speed; merging, the same test at the merge point, else a following TTC after the merge.
  No TTC (NaN) when no collision is predicted, once a vehicle has left, or when a vehicle stands.
- **DRAC** at a step: following, ``(v_f - v_l)^2 / (2 gap)``; crossing, the smaller of the two
  decelerations that let one vehicle arrive only when the other has left,
  ``2 (v_1 - d_entry_1 / t_exit_2) / t_exit_2``; merging, the deceleration to stop before the merge
  point when a collision there is predicted, else the following one. NaN where none is needed.
- **PET** of the run: the time from the first vehicle leaving the conflict area until the second
  enters it (crossing only, as in SSM; NaN when the second never enters or they touch inside), from the
  positions of every SUMO step, interpolated within the step.

All inputs are per SUMO step: the front's arc position on its path (SUMO lane positions, as
:class:`cosim.paths.LanePath` measures them) and the speed, for the states SUMO reports at ``time_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import LineString, Point

from sightline.core.tables import EncounterKind
from sightline.cosim.paths import LanePath, PathPair

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ConflictArea:
    """Where two paths conflict, for the vehicles in the order of ``paths`` given to :func:`conflict_area`.

    Attributes:
        kind: ``crossing``, ``merging`` or ``following``.
        entry_m: per vehicle, the front arc position at which it enters the area.
        exit_m: per vehicle, the front arc position at which its rear has left (last arc + length).
        shared_m: following: the length of the common first lanes (arc coordinates agree there).
    """

    kind: EncounterKind
    entry_m: tuple[float, float]
    exit_m: tuple[float, float]
    shared_m: float = 0.0


def _shared_prefix_m(a: LanePath, b: LanePath) -> float:
    """Arc length of the lanes both paths start with (their arc coordinates agree there)."""
    n = 0
    for la, lb in zip(a.lanes, b.lanes, strict=False):
        if la != lb:
            break
        n += 1
    return a.length_m if n == len(a.lanes) else float(a.lane_starts_m[n])


def conflict_area(
    pair: PathPair, paths: tuple[LanePath, LanePath], length_m: float, width_m: float
) -> ConflictArea | None:
    """The SSM conflict area of ``pair`` for vehicles on ``paths`` (the pair's paths in either order), or
    None where the centre lines never come within half a vehicle width (e.g. adjacent opposite lanes)."""
    a, b = paths
    if pair.kind == EncounterKind.FOLLOWING:
        shared = _shared_prefix_m(a, b)
        return ConflictArea(
            EncounterKind.FOLLOWING, (0.0, 0.0), (shared + length_m, shared + length_m), shared
        )
    shares_lane = any(lane in b.lanes for lane in a.lanes)
    if pair.kind == EncounterKind.MERGING or shares_lane:
        common = next((lane for lane in a.lanes if lane in b.lanes), None)
        if common is None:
            return None
        ea = float(a.lane_starts_m[a.lanes.index(common)])
        eb = float(b.lane_starts_m[b.lanes.index(common)])
        return ConflictArea(EncounterKind.MERGING, (ea, eb), (ea + length_m, eb + length_m))
    cross = _crossing_geometric(a, b)
    if cross is None:
        return None
    ga, gb = cross
    ea = _crossing_entry_m(a, ga, b, gb, width_m)
    eb = _crossing_entry_m(b, gb, a, ga, width_m)
    return ConflictArea(EncounterKind.CROSSING, (ea, eb), (ea + width_m + length_m, eb + width_m + length_m))


def _crossing_geometric(a: LanePath, b: LanePath) -> tuple[float, float] | None:
    """Distances along ``a``'s and ``b``'s sampled centre lines of the first point (along ``a``) where
    they cross."""
    line_b = LineString(b.xy_m)
    line_a = LineString(a.xy_m)
    hit = line_a.intersection(line_b)
    if hit.is_empty:
        return None
    points = [g for g in getattr(hit, "geoms", [hit]) if isinstance(g, Point)]
    if not points:
        return None
    first = min(points, key=lambda p: line_a.project(p))
    return float(line_a.project(first)), float(line_b.project(first))


def _lane_width_at(path: LanePath, s_m: float, default_m: float) -> float:
    """Width of the lane of ``path`` at arc ``s_m`` (``default_m`` where the path does not know it)."""
    if not path.lane_widths_m or len(path.lane_widths_m) != len(path.lanes):
        return default_m
    k = int(np.searchsorted(np.asarray(path.lane_starts_m), s_m, side="right")) - 1
    return path.lane_widths_m[max(k, 0)]


def _crossing_entry_m(
    ego: LanePath, ego_cross_m: float, foe: LanePath, foe_cross_m: float, foe_width_m: float
) -> float:
    """SSM's conflict entry on ``ego`` (a SUMO lane position) for the centre lines crossing at the given
    distances along them: ``MSLink`` puts the crossing of the foe's lane
    ``lane_w * (2 / max(sin angle, 0.2) - 1) / 2`` before the centre lines' crossing (the foe lane's
    border, with a margin that grows at shallow angles), and ``MSDevice_SSM`` moves it on by half the
    foe lane's width less half the foe's width. At a right angle that is half the foe's width before
    the crossing."""
    lane_w = _lane_width_at(foe, _arc_at(foe, foe_cross_m), foe_width_m)
    sin = max(_sin_at(ego, ego_cross_m, foe, foe_cross_m), 0.2)
    conflict_size = lane_w * (2.0 / sin - 1.0)
    border_m = max(ego_cross_m - 0.5 * conflict_size, _lane_start_geometric(ego, ego_cross_m))
    return _arc_at(ego, border_m) + 0.5 * (lane_w - foe_width_m)


def _lane_start_geometric(path: LanePath, geometric_m: float) -> float:
    """Distance along the sampled centre line to the start of the lane at ``geometric_m`` (``MSLink``
    keeps a conflict on the lane where the centre lines cross: on an internal lane after an internal
    junction the entry is no earlier than that lane's start)."""
    if not path.lane_starts_m:
        return 0.0
    cum = _cum(path)
    s = float(np.interp(geometric_m, cum, path.s_m))
    k = int(np.searchsorted(np.asarray(path.lane_starts_m), s, side="right")) - 1
    return float(np.interp(path.lane_starts_m[max(k, 0)], path.s_m, cum))


def _sin_at(a: LanePath, a_m: float, b: LanePath, b_m: float) -> float:
    """|sin| of the angle between the two centre lines' segments at the given distances along them."""
    return abs(math.sin(_segment_heading(a, a_m) - _segment_heading(b, b_m)))


def _segment_heading(path: LanePath, geometric_m: float) -> float:
    cum = _cum(path)
    k = int(np.clip(np.searchsorted(cum, geometric_m, side="right") - 1, 0, len(cum) - 2))
    d = path.xy_m[k + 1] - path.xy_m[k]
    return math.atan2(float(d[1]), float(d[0]))


def _cum(path: LanePath) -> FloatArray:
    seg = np.hypot(np.diff(path.xy_m[:, 0]), np.diff(path.xy_m[:, 1]))
    return np.concatenate([[0.0], np.cumsum(seg)])


def _arc_at(path: LanePath, geometric_m: float) -> float:
    """SUMO lane position at a distance measured along the path's sampled centre line."""
    return float(np.interp(geometric_m, _cum(path), path.s_m))


@dataclass(frozen=True)
class Measures:
    """SSM measures of one run: per step ``ttc_s`` and ``drac_mps2`` (N,) (NaN: none), and ``pet_s``."""

    ttc_s: FloatArray
    drac_mps2: FloatArray
    pet_s: float

    @property
    def min_ttc_s(self) -> float:
        return _nanmin(self.ttc_s)

    @property
    def max_drac_mps2(self) -> float:
        finite = self.drac_mps2[np.isfinite(self.drac_mps2)]
        return float(finite.max()) if len(finite) else math.nan


def _nanmin(x: FloatArray) -> float:
    finite = x[np.isfinite(x)]
    return float(finite.min()) if len(finite) else math.nan


def ssm_measures(
    area: ConflictArea, s_m: FloatArray, v_mps: FloatArray, time_s: FloatArray, length_m: float
) -> Measures:
    """Per-step TTC and DRAC and the run's PET (see the module docstring).

    Args:
        area: from :func:`conflict_area`, vehicles in the order of the rows below.
        s_m: (2, N) front arc positions per step.
        v_mps: (2, N) speeds per step.
        time_s: (N,) the steps' times.
        length_m: vehicle length.
    """
    s = np.asarray(s_m, dtype=np.float64)
    v = np.asarray(v_mps, dtype=np.float64)
    if area.kind == EncounterKind.FOLLOWING:
        ttc, drac = _following(s, v, area.shared_m, length_m)
        return Measures(ttc, drac, math.nan)
    entry = np.asarray(area.entry_m)[:, None]
    exit_ = np.asarray(area.exit_m)[:, None]
    d_in, d_out = entry - s, exit_ - s
    if area.kind == EncounterKind.MERGING:
        ttc, drac = _merging(d_in, d_out, v, length_m)
        return Measures(ttc, drac, math.nan)  # SSM defines no PET for merging
    ttc, drac = _crossing(d_in, d_out, v, _decelerations(v, time_s))
    return Measures(ttc, drac, _pet(d_in, d_out, np.asarray(time_s, dtype=np.float64)))


def constant_speed_ttc(area: ConflictArea, s_m: FloatArray, v_mps: FloatArray, length_m: float) -> FloatArray:
    """SSM's TTC of independent state pairs with both speeds held constant (no deceleration is
    extrapolated: a V2V message carries a speed, not an acceleration).

    What a receiver computes when broadcasts carry the sender's route (intent sharing): its own front
    arc position and speed, the sender's moved on from the message, and both paths' conflict area.

    Args:
        area: from :func:`conflict_area`, vehicles in the order of the rows below.
        s_m: (2, M) front arc positions, one column per state pair.
        v_mps: (2, M) speeds.
        length_m: vehicle length.

    Returns:
        (M,) TTC in s, NaN where no collision is predicted (see the module docstring).
    """
    s = np.asarray(s_m, dtype=np.float64).reshape(2, -1)
    v = np.asarray(v_mps, dtype=np.float64).reshape(2, -1)
    if area.kind == EncounterKind.FOLLOWING:
        return _following(s, v, area.shared_m, length_m)[0]
    d_in = np.asarray(area.entry_m)[:, None] - s
    d_out = np.asarray(area.exit_m)[:, None] - s
    if area.kind == EncounterKind.MERGING:
        return _merging(d_in, d_out, v, length_m)[0]
    return _crossing(d_in, d_out, v, np.zeros_like(v))[0]


def _decelerations(v: FloatArray, time_s: FloatArray) -> FloatArray:
    """(2, N) each step's acceleration where negative (SSM extrapolates decelerations only), else 0;
    the first step counts as from standstill (vehicles are inserted at speed 0)."""
    dt = np.diff(np.asarray(time_s, dtype=np.float64), prepend=0.0)
    dt[0] = dt[1] if len(dt) > 1 else 1.0
    return np.minimum(np.diff(v, axis=1, prepend=0.0) / dt, 0.0)


def _following(
    s: FloatArray, v: FloatArray, shared_m: float, length_m: float
) -> tuple[FloatArray, FloatArray]:
    lead = np.argmax(s, axis=0)
    idx = np.arange(s.shape[1])
    s_l, s_f = s[lead, idx], s[1 - lead, idx]
    v_l, v_f = v[lead, idx], v[1 - lead, idx]
    gap = s_l - length_m - s_f
    on_shared = s_l <= shared_m  # SSM: following ends once the leader's front turns off the common lanes
    dv = v_f - v_l
    closing = on_shared & (dv > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(closing & (gap > 0), gap / dv, np.nan)
        ttc = np.where(closing & (gap <= 0), 0.0, ttc)
        drac = np.where(on_shared & (gap > 0), np.where(dv > 0, 0.5 * dv * dv / gap, 0.0), np.nan)
    return ttc, drac


def _times(d: FloatArray, v: FloatArray) -> FloatArray:
    """Constant-speed time to cover ``d`` (NaN for a standing vehicle)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(v > 0, d / v, np.nan)


def _arrival_s(d: FloatArray, v: FloatArray, decel: FloatArray) -> FloatArray:
    """SSM's estimated time to cover ``d`` at speed ``v`` keeping a deceleration ``decel`` <= 0
    (``MSCFModel::estimateArrivalTime``): 0 once covered, ``inf`` where the vehicle stops first."""
    with np.errstate(divide="ignore", invalid="ignore"):
        plain = np.where(v > 0, d / v, np.inf)
        disc = v * v + 2.0 * decel * d
        braking = np.where(disc >= 0, (-v + np.sqrt(np.maximum(disc, 0.0))) / decel, np.inf)
    t = np.where(decel < 0, braking, plain)
    return np.where(d <= 0, 0.0, t)


def _crossing(
    d_in: FloatArray, d_out: FloatArray, v: FloatArray, decel: FloatArray
) -> tuple[FloatArray, FloatArray]:
    t_in, t_out = _arrival_s(d_in, v, decel), _arrival_s(d_out, v, decel)
    entered, left = d_in < 0, d_out < 0
    n = d_in.shape[1]
    idx = np.arange(n)
    # the leader: the one inside, else the one estimated to enter first
    first = np.where(t_in[0] < t_in[1], 0, 1)
    lead = np.where(entered[0] & ~entered[1], 0, np.where(entered[1] & ~entered[0], 1, first))
    fol = 1 - lead
    active = ~left.any(axis=0) & ~(entered[0] & entered[1])
    hit = active & (t_in[fol, idx] <= t_out[lead, idx]) & np.isfinite(t_in[fol, idx])
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = d_in[fol, idx]
        v_f = v[fol, idx]
        ttc = np.where(hit & (gap <= 0), 0.0, np.where(hit & (v_f > 0), gap / v_f, np.nan))
    # DRAC: the smaller deceleration that lets one vehicle arrive only when the other has left
    drac = np.full(n, np.inf)
    for i in (0, 1):
        j = 1 - i
        with np.errstate(divide="ignore", invalid="ignore"):
            need = 2.0 * (v[i] - d_in[i] / t_out[j]) / t_out[j]
            stop = np.where(d_in[i] > 0, 0.5 * v[i] ** 2 / d_in[i], np.inf)
        value = np.where(np.isfinite(t_out[j]), need, np.where(np.isfinite(t_in[j]), stop, np.inf))
        drac = np.where(d_in[i] > 0, np.minimum(drac, value), drac)
    drac = np.where(np.isfinite(drac) & (drac > 0), drac, np.nan)
    drac = np.where(left.any(axis=0), 0.0, drac)
    return ttc, drac


def _merging(
    d_in: FloatArray, d_out: FloatArray, v: FloatArray, length_m: float
) -> tuple[FloatArray, FloatArray]:
    t_in, t_out = _times(d_in, v), _times(d_out, v)
    n = d_in.shape[1]
    idx = np.arange(n)
    ok = np.isfinite(t_in).all(axis=0)
    lead = np.where(ok, np.argmin(np.where(ok, t_in, 0.0), axis=0), 0)
    fol = 1 - lead
    v_l, v_f = v[lead, idx], v[fol, idx]
    d_f, d_l = d_in[fol, idx], d_in[lead, idx]
    at_merge = ok & (t_out[lead, idx] >= t_in[fol, idx])
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc_merge = np.where(d_f <= 0, 0.0, d_f / v_f)
        drac_merge = np.where(d_f > 0, 0.5 * v_f * v_f / d_f, np.nan)
        gap_after = d_f - t_out[lead, idx] * v_f
        dv = v_f - v_l
        ttc_after = np.where(dv > 0, t_out[lead, idx] + np.maximum(gap_after, 0.0) / dv, np.nan)
        g0 = d_f - d_l - length_m
        drac_after = np.where(g0 >= 0, np.where(dv > 0, 0.5 * dv * dv / g0, 0.0), np.nan)
    ttc = np.maximum(np.where(ok, np.where(at_merge, ttc_merge, ttc_after), np.nan), 0.0)
    drac = np.where(ok, np.where(at_merge, drac_merge, drac_after), np.nan)
    # both past the merge point: a following situation on the common lane (positions along it: -d_in)
    merged = (d_in <= 0).all(axis=0)
    f_ttc, f_drac = _following(-d_in, v, math.inf, length_m)
    return np.where(merged, f_ttc, ttc), np.where(merged, f_drac, drac)


def _crossing_time(d: FloatArray, time_s: FloatArray) -> float:
    """First time ``d`` (decreasing) reaches 0, interpolated linearly within the step; NaN if never."""
    past = np.flatnonzero(d <= 0)
    if len(past) == 0:
        return math.nan
    k = int(past[0])
    if k == 0 or d[k - 1] == d[k]:
        return float(time_s[k])
    w = d[k - 1] / (d[k - 1] - d[k])
    return float(time_s[k - 1] + w * (time_s[k] - time_s[k - 1]))


def _pet(d_in: FloatArray, d_out: FloatArray, time_s: FloatArray) -> float:
    enter = [_crossing_time(d_in[i], time_s) for i in (0, 1)]
    leave = [_crossing_time(d_out[i], time_s) for i in (0, 1)]
    if math.isnan(leave[0]) and math.isnan(leave[1]):
        return math.nan
    first = 0 if math.isnan(leave[1]) or (not math.isnan(leave[0]) and leave[0] <= leave[1]) else 1
    second = 1 - first
    if math.isnan(enter[second]) or enter[second] < leave[first]:
        return math.nan
    return enter[second] - leave[first]
