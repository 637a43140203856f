"""Lane paths through a network and the conflicting path pairs, derived from geometry alone.

A *path* is the lane sequence a vehicle follows from a fringe lane to a sink lane (internal junction
lanes included). Its arc coordinate ``s`` is SUMO's: the sum of lane lengths, so ``s`` equals the
vehicle's departure position plus ``vehicle.getDistance``. Two paths *conflict* where their centre
lines come closer than the sum of the vehicles' half widths: crossing, merging, or shared lanes
(following / rear-end). Nothing here is specific to one network.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from sightline.core.tables import EncounterKind
from sightline.cosim.errors import NetworkError
from sightline.cosim.networks import Network

FloatArray = NDArray[np.float64]

SAMPLE_STEP_M = 0.02


@dataclass(frozen=True)
class LanePath:
    """One drivable lane sequence.

    Attributes:
        id: stable id ``<first lane>-><last lane>``, with ``~2``, ``~3``, ... for further paths between
            the same two lanes (:func:`enumerate_paths`), so it names one path.
        lanes: lane ids in driving order, internal lanes included.
        edges: the non-internal edge ids (a SUMO route).
        depart_lane: lane index on the first edge.
        s_m: (K,) arc samples every ~2 cm from 0 to ``length_m``, in SUMO lane positions.
        xy_m: (K, 2) centre-line points at ``s_m``.
        heading_rad: (K,) driving direction at ``s_m`` (counter-clockwise from +x).
        first_lane_length_m: length of the first lane (departure positions must lie on it).
        lane_starts_m: arc position where each of ``lanes`` starts (empty: not known).
        lane_widths_m: width of each of ``lanes`` (empty: not known; the conflict area then takes the
            vehicle's width for the lane's).
    """

    id: str
    lanes: tuple[str, ...]
    edges: tuple[str, ...]
    depart_lane: int
    s_m: FloatArray = field(repr=False)
    xy_m: FloatArray = field(repr=False)
    heading_rad: FloatArray = field(repr=False)
    first_lane_length_m: float
    lane_starts_m: tuple[float, ...] = ()
    lane_widths_m: tuple[float, ...] = ()
    _grid: _ArcGrid = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_grid", _ArcGrid(self.s_m, self.xy_m))

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    def locate(self, s_m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Centre-line x, y and heading at arc positions ``s_m`` (any shape), clamped to the path."""
        idx, w = self._grid.interval(s_m)
        x, y = self._grid.xy(idx, w)
        return x, y, self.heading_rad[idx]

    def locate_xy(self, s_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The x, y of :meth:`locate` only."""
        idx, w = self._grid.interval(s_m)
        return self._grid.xy(idx, w)

    @property
    def arc_grid(self) -> ArcGridArrays:
        """The interpolation tables behind :meth:`locate_xy`, for compiled loops that locate points the
        same way (:func:`cosim.encounter_kernels.predict_rows`)."""
        return self._grid.arrays


ArcGridArrays = tuple[
    FloatArray,
    NDArray[np.intp],
    float,
    int,
    FloatArray,
    NDArray[np.bool_],
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    float,
    bool,
]
""":attr:`LanePath.arc_grid`: ``(s, table, inv_cell, last, ds, nonzero, x0, y0, dx, dy, length_m,
exact_grid)`` of :class:`_ArcGrid`."""


class _ArcGrid:
    """Interpolation tables of a path's samples ``(s_m, xy_m)`` for :meth:`LanePath.locate`.

    The samples are piecewise uniform (each lane is sampled evenly), so the sample interval holding an
    arc position is found by index arithmetic: a uniform grid finer than the smallest sample spacing
    maps each grid cell to the interval holding its start, and one comparison on each side corrects by
    at most one interval. Results are bit-identical to ``searchsorted`` followed by linear interpolation.
    """

    def __init__(self, s_m: FloatArray, xy_m: FloatArray) -> None:
        s = np.ascontiguousarray(s_m, dtype=np.float64)
        self.s = s
        self.length_m = float(s[-1])
        self.last = len(s) - 2
        ds = np.diff(s)
        self.nonzero = ds > 0
        self.positive = bool(np.all(self.nonzero))
        self.ds = ds if self.positive else np.where(self.nonzero, ds, 1.0)
        self.x0 = np.ascontiguousarray(xy_m[:-1, 0])
        self.y0 = np.ascontiguousarray(xy_m[:-1, 1])
        self.dx = xy_m[1:, 0] - xy_m[:-1, 0]
        self.dy = xy_m[1:, 1] - xy_m[:-1, 1]
        pos = ds[ds > 0]
        cell = 0.5 * float(pos.min()) if len(pos) else 1.0
        self.inv_cell = 1.0 / cell
        n_cells = int(self.length_m * self.inv_cell) + 2
        starts = np.arange(n_cells) * cell
        self.table = np.clip(np.searchsorted(s, starts, side="right") - 1, 0, self.last)
        # coincident samples (zero-length intervals) break the one-step correction: binary search there
        self.exact_grid = self.positive
        self.arrays: ArcGridArrays = (
            self.s,
            np.ascontiguousarray(self.table, dtype=np.intp),
            self.inv_cell,
            self.last,
            np.ascontiguousarray(self.ds),
            np.ascontiguousarray(self.nonzero),
            self.x0,
            self.y0,
            np.ascontiguousarray(self.dx),
            np.ascontiguousarray(self.dy),
            self.length_m,
            self.exact_grid,
        )

    def interval(self, s_m: FloatArray) -> tuple[NDArray[np.intp], FloatArray]:
        """Index of the sample interval holding each (clamped) ``s_m`` and the weight within it."""
        s = np.clip(s_m, 0.0, self.length_m)
        if self.exact_grid:
            t = self.table[np.minimum((s * self.inv_cell).astype(np.intp), len(self.table) - 1)]
            idx = t + (self.s[t + 1] <= s) - (self.s[t] > s)
            np.clip(idx, 0, self.last, out=idx)
        else:
            idx = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, self.last)
        if self.positive:
            w = (s - self.s[idx]) / self.ds[idx]
        else:
            w = np.where(self.nonzero[idx], (s - self.s[idx]) / self.ds[idx], 0.0)
        return idx, w

    def xy(self, idx: NDArray[np.intp], w: FloatArray) -> tuple[FloatArray, FloatArray]:
        return self.x0[idx] + w * self.dx[idx], self.y0[idx] + w * self.dy[idx]


@dataclass(frozen=True)
class PathPair:
    """Two paths whose corridors meet.

    Attributes:
        kind: ``crossing``, ``merging`` or ``following`` (shared first lane).
        conflict_m: for each path, (first, last) arc position where it is within contact distance of the
            other path; a run is over once both vehicles' rear ends are past ``last``.
    """

    a: LanePath
    b: LanePath
    kind: EncounterKind
    conflict_m: tuple[tuple[float, float], tuple[float, float]]
    near_m: tuple[tuple[float, float], tuple[float, float]]
    """Like ``conflict_m`` but within ``contact_m + near_extra_m``: outside it the boxes are far apart."""

    @cached_property
    def _front_bound(self) -> _FrontBound:
        """Built on first use: a network may have thousands of pairs, a study samples few of them."""
        return _FrontBound(self.a, self.b)

    @property
    def id(self) -> str:
        return f"{self.a.id}|{self.b.id}"

    def front_distance_bound(
        self, paths: tuple[LanePath, LanePath], s0_m: FloatArray, s1_m: FloatArray
    ) -> NDArray[np.float32]:
        """A lower bound on the distance between the centre-line points at ``s0_m`` on ``paths[0]`` and
        ``s1_m`` on ``paths[1]`` (``paths`` is this pair in either order; arrays broadcast), metres."""
        fb = self._front_bound
        if paths[0] is self.a:
            return fb.table[fb.cell(fb.a, s0_m), fb.cell(fb.b, s1_m)]
        return fb.table[fb.cell(fb.a, s1_m), fb.cell(fb.b, s0_m)]

    def front_bound_table(self, paths: tuple[LanePath, LanePath]) -> tuple[NDArray[np.float32], bool, float]:
        """What :meth:`front_distance_bound` reads, for compiled loops: (the cell table, indexed
        ``[cell on pair.a, cell on pair.b]``; whether ``paths`` is in the pair's order; the inverse cell
        size). A cell index is ``min(int(clip(s, 0, path length) * inverse), cells - 1)``."""
        return self._front_bound.table, paths[0] is self.a, 1.0 / FRONT_BOUND_CELL_M


FRONT_BOUND_CELL_M = 0.1


class _FrontBound:
    """Cell table of lower bounds on the distance between two paths' centre-line points.

    Each path is cut into arc cells of ``FRONT_BOUND_CELL_M``; a point in a cell lies within
    ``lipschitz * cell / 2`` of the cell's midpoint (``locate`` interpolates linearly, so the centre line
    moves at most ``lipschitz`` metres per metre of arc), so the midpoint distance minus both radii (and a
    millimetre for rounding) bounds the distance of any two points of the two cells from below.
    """

    def __init__(self, a: LanePath, b: LanePath) -> None:
        self.a = self._cells(a)
        self.b = self._cells(b)
        (xa, ya, ra, _), (xb, yb, rb, _) = self.a, self.b
        d = np.hypot(xa[:, None] - xb[None, :], ya[:, None] - yb[None, :]) - ra - rb - 1e-3
        self.table = np.asarray(np.maximum(d, 0.0), dtype=np.float32)

    @staticmethod
    def _cells(path: LanePath) -> tuple[FloatArray, FloatArray, float, float]:
        cell = FRONT_BOUND_CELL_M
        n = max(1, int(np.ceil(path.length_m / cell)))
        x, y = path.locate_xy(np.minimum((np.arange(n) + 0.5) * cell, path.length_m))
        ds = np.diff(path.s_m)
        step = np.hypot(np.diff(path.xy_m[:, 0]), np.diff(path.xy_m[:, 1]))
        moving = ds > 0
        lipschitz = float(np.max(step[moving] / ds[moving])) if moving.any() else 1.0
        return x, y, lipschitz * 0.5 * cell, path.length_m

    @staticmethod
    def cell(cells: tuple[FloatArray, FloatArray, float, float], s_m: FloatArray) -> NDArray[np.intp]:
        n = len(cells[0])
        idx = (np.clip(s_m, 0.0, cells[3]) * (1.0 / FRONT_BOUND_CELL_M)).astype(np.intp)
        return np.minimum(idx, n - 1, out=idx)


def _lane_chain(net: Network, to_lane: str, via: str) -> list[str]:
    chain: list[str] = []
    cur = via
    seen: set[str] = set()
    while cur and cur not in seen:
        seen.add(cur)
        chain.append(cur)
        nxt = [v for (t, v) in net.lanes[cur].outgoing if t == to_lane] if cur in net.lanes else []
        cur = nxt[0] if nxt else ""
    return [*chain, to_lane]


def _sample_path(net: Network, lanes: list[str]) -> tuple[FloatArray, FloatArray]:
    """Dense (s, xy) samples of a lane sequence; s in SUMO lane positions."""
    s_parts: list[FloatArray] = []
    xy_parts: list[FloatArray] = []
    offset = 0.0
    for lid in lanes:
        lane = net.lanes[lid]
        seg = np.diff(lane.shape, axis=0)
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        geom = cum[-1]
        n = max(2, int(np.ceil(lane.length_m / SAMPLE_STEP_M)) + 1)
        t = np.linspace(0.0, lane.length_m, n)
        g = t * (geom / lane.length_m) if lane.length_m > 0 else t * 0.0
        x = np.interp(g, cum, lane.shape[:, 0])
        y = np.interp(g, cum, lane.shape[:, 1])
        start = 1 if s_parts else 0
        s_parts.append(offset + t[start:])
        xy_parts.append(np.stack([x, y], axis=1)[start:])
        offset += lane.length_m
    return np.concatenate(s_parts), np.concatenate(xy_parts, axis=0)


def enumerate_paths(net: Network, max_paths: int | None = None) -> list[LanePath]:
    """Every lane path from a fringe lane (no incoming connection) to a sink lane (no outgoing one).

    ``max_paths``: refuse (``NetworkError``) a network with more paths than this (the count grows
    exponentially with the junctions of a large imported extract)."""
    normal = {lid: lane for lid, lane in net.lanes.items() if not lane.internal}
    has_incoming = {t for lane in normal.values() for (t, _) in lane.outgoing}
    sources = sorted(lid for lid in normal if lid not in has_incoming)
    paths: list[LanePath] = []

    def walk(seq: list[str]) -> None:
        last = normal[seq[-1]]
        if not last.outgoing:
            lanes = list(seq)
            s, xy = _sample_path(net, lanes)
            d = np.diff(xy, axis=0)
            heading = np.arctan2(d[:, 1], d[:, 0])
            heading = np.concatenate([heading, heading[-1:]])
            edges = tuple(
                dict.fromkeys(net.lanes[lid].edge_id for lid in lanes if not net.lanes[lid].internal)
            )
            first = net.lanes[lanes[0]]
            starts = np.concatenate([[0.0], np.cumsum([net.lanes[lid].length_m for lid in lanes])[:-1]])
            if max_paths is not None and len(paths) >= max_paths:
                raise NetworkError(
                    f"{net.source.folder}: more than {max_paths} lane paths from a fringe lane to a sink "
                    "lane; import a smaller area (--bbox)"
                )
            paths.append(
                LanePath(
                    id=f"{lanes[0]}->{lanes[-1]}",
                    lanes=tuple(lanes),
                    edges=edges,
                    depart_lane=first.index,
                    s_m=s,
                    xy_m=xy,
                    heading_rad=heading,
                    first_lane_length_m=first.length_m,
                    lane_starts_m=tuple(float(x) for x in starts),
                    lane_widths_m=tuple(float(net.lanes[lid].width_m) for lid in lanes),
                )
            )
            return
        for to_lane, via in last.outgoing:
            if to_lane in seq:
                continue
            chain = _lane_chain(net, to_lane, via)
            walk(seq + chain)

    for src in sources:
        walk([src])
    if not paths:
        raise NetworkError(f"{net.source.folder}: no drivable lane path from a fringe lane to a sink lane")
    return _unique_ids(paths)


def _unique_ids(paths: list[LanePath]) -> list[LanePath]:
    """The paths with ids that name one path each: a second (third, ...) path between the same first and
    last lane, by other lanes in between (a street grid has them), gets ``~2`` (``~3``, ...) in walk
    order; the first keeps the plain ``<first lane>-><last lane>``."""
    seen: dict[str, int] = {}
    out = []
    for p in paths:
        n = seen[p.id] = seen.get(p.id, 0) + 1
        out.append(p if n == 1 else dataclasses.replace(p, id=f"{p.id}~{n}"))
    return out


EXTENT_BLOCK = 16
"""Points per block in :func:`_extent`'s coarse pass."""


def _block_reach_m(path: LanePath) -> float:
    """How far (m) a block of :data:`EXTENT_BLOCK` consecutive samples of ``path`` can reach from its
    first sample."""
    xy = path.xy_m
    step = np.hypot(np.diff(xy[:, 0]), np.diff(xy[:, 1]))
    return float(step.max()) * EXTENT_BLOCK if len(step) else 0.0


def _extent(path: LanePath, tree: cKDTree, radius_m: float, reach: float) -> tuple[float, float] | None:
    """First and last arc position where ``path`` comes within ``radius_m`` of the other path (its KD
    ``tree``). A coarse pass queries one point per block of :data:`EXTENT_BLOCK` consecutive samples
    with the radius widened by the block's ``reach`` (:func:`_block_reach_m`), so only blocks that may
    hold a point within ``radius_m`` are queried point by point: the same answer as querying every
    sample."""
    xy = path.xy_m
    n = len(xy)
    anchors = np.arange(0, n, EXTENT_BLOCK)
    coarse, _ = tree.query(xy[anchors], distance_upper_bound=radius_m + reach + 1e-9)
    blocks = anchors[np.isfinite(coarse)].tolist()

    def near_in(start: int) -> NDArray[np.intp]:
        idx = np.arange(start, min(start + EXTENT_BLOCK, n))
        dist, _ = tree.query(xy[idx], distance_upper_bound=radius_m)
        return idx[np.isfinite(dist)]

    # only the first and the last near sample matter: scan the candidate blocks from each end
    first = next((hit[0] for b in blocks if len(hit := near_in(b))), None)
    if first is None:
        return None
    last = next(hit[-1] for b in reversed(blocks) if len(hit := near_in(b)))
    return float(path.s_m[first]), float(path.s_m[last])


def conflicting_pairs(paths: list[LanePath], contact_m: float, near_extra_m: float = 0.8) -> list[PathPair]:
    """All unordered path pairs (a path with itself included) whose centre lines come within ``contact_m``.

    ``near_extra_m`` widens the zone used to decide where the boxes can come close at all: outside
    ``near_m`` two boxes of width ``contact_m`` are more than ``near_extra_m`` apart.
    """
    pairs: list[PathPair] = []
    trees = [cKDTree(p.xy_m) for p in paths]
    reach = [_block_reach_m(p) for p in paths]
    for i, j in itertools.combinations_with_replacement(range(len(paths)), 2):
        a, b = paths[i], paths[j]
        if i == j:
            kind = EncounterKind.FOLLOWING
            whole = ((0.0, a.length_m), (0.0, b.length_m))
            pairs.append(PathPair(a, b, kind, whole, whole))
            continue
        za = _extent(a, trees[j], contact_m, reach[i])
        zb = _extent(b, trees[i], contact_m, reach[j]) if za is not None else None
        if za is None or zb is None:
            continue
        if a.lanes[0] == b.lanes[0]:
            kind = EncounterKind.FOLLOWING
        elif a.lanes[-1] == b.lanes[-1]:
            kind = EncounterKind.MERGING
        else:
            kind = EncounterKind.CROSSING
        na = _extent(a, trees[j], contact_m + near_extra_m, reach[i]) or za
        nb = _extent(b, trees[i], contact_m + near_extra_m, reach[j]) or zb
        pairs.append(PathPair(a, b, kind, (za, zb), (na, nb)))
    return pairs
