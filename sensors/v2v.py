"""V2V: per-run equipment, periodic kinematic broadcasts, the channel, and cooperative features (eqs. 5-8).

Broadcast content (id, generation time, rear-axle position, heading, speed): the QCar's axles are
symmetric about the body centre, so the rear axle is half the wheelbase
(:data:`core.qcar.QCAR_WHEELBASE_M`, 0.256 m) behind it along the heading. The receiver converts back
to the body centre with the broadcast heading.

Schedule. Realistic channel: each equipped vehicle broadcasts every ``1 / rate_hz`` s on its own grid,
with a phase drawn once per run; a message is generated at the first sim step at or after each grid
time and carries that step's state. Messages reach each receiver per the channel (:class:`Channel`);
the receiver keeps the newest one per sender (by generation time). Ideal channel: the paper's
abstraction (section III-D: received "reliably within the temporal resolution of the perception
pipeline", delays, losses and synchronization errors not modelled): at every perception frame each
equipped vehicle's state of that frame reaches every receiver at once (:meth:`V2VNetwork.frame`);
``rate_hz`` applies to the realistic channel only. The realistic channel with every part switched
off is the 10 Hz asynchronous schedule without impairments.

Cooperative features at a frame time t: the latest message is carried to t by the configured
extrapolation, converted to the body centre, then to the ego body frame with eqs. (5)-(6) and to
range/bearing with eq. (7). Models (``v2v.extrapolation``):

* ``twist`` (default): rigid-body motion. The last two messages of the sender give the relative pose
  (translation of the body centre in the earlier message's axes, unwrapped heading change: angle
  unwrapping, so a heading crossing +-pi does not fake a full turn); its SE(2) logarithm per metre
  travelled is carried on for the distance covered at constant acceleration (speed change between the
  two messages over their interval, never reversing through a stop). Exact on straight segments at
  constant acceleration and on arcs; with a single message it is ``ca``.
* ``ca``: constant acceleration along the broadcast heading; ``cv``: constant velocity along the
  broadcast heading (recovers the true state only at constant speed on straight segments); ``ctrv``:
  constant turn rate from the last two messages' unwrapped headings at constant speed; ``hold``: none.

On the realistic channel this recovers the sender's state at t up to how much its motion changed since
the message (at least 1 / rate_hz old at times, plus latency): a target entering or leaving a turn
within that time is off by centimetres. On the ideal channel the message is of the frame itself
(age 0), so the features are exact. The same message is also carried to the previous frame's time for
relative motion (see :mod:`sensors.fusion`); with the ideal channel's consecutive messages the twist
model carries it back exactly onto the previous message.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sightline.sensors.config import ChannelConfig, V2VConfig
from sightline.sensors.geometry import Footprints, range_bearing_xy, world_to_ego_xy, wrap_angle_f
from sightline.sensors.registry import Registry
from sightline.sensors.snapshot import Snapshot

_EPS_S = 1e-9


class V2VMessage(NamedTuple):
    """One broadcast as received.

    Attributes:
        sender_id: broadcasting vehicle.
        gen_time_s: generation time (sim time of the step whose state it carries).
        x_m, y_m: rear-axle position, world.
        heading_rad, speed_mps: sender state at generation.
        arrival_time_s: when the receiver got it.
    """

    sender_id: str
    gen_time_s: float
    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    arrival_time_s: float


def draw_equipment(
    vehicle_ids: Sequence[str], penetration: float, rng: np.random.Generator
) -> dict[str, bool]:
    """Each vehicle equipped independently with probability ``penetration`` (one uniform per vehicle)."""
    u = rng.random(len(vehicle_ids))
    return {vid: bool(u[k] < penetration) for k, vid in enumerate(vehicle_ids)}


def rear_axle_position(x_m: float, y_m: float, heading_rad: float, offset_m: float) -> tuple[float, float]:
    """Body centre -> rear axle, ``offset_m`` behind along the heading."""
    return x_m - offset_m * math.cos(heading_rad), y_m - offset_m * math.sin(heading_rad)


def body_centre_from_rear_axle(
    x_m: float, y_m: float, heading_rad: float, offset_m: float
) -> tuple[float, float]:
    """Rear axle -> body centre (inverse of :func:`rear_axle_position`)."""
    return x_m + offset_m * math.cos(heading_rad), y_m + offset_m * math.sin(heading_rad)


DELIVERY_CURVES: Registry[Callable[[float, float], float]] = Registry("delivery curve")
"""Link margin (dB), scale (dB) -> delivery probability."""
DELIVERY_CURVES.register("logistic", lambda m, s: 1.0 / (1.0 + math.exp(-max(min(m / s, 700.0), -700.0))))
DELIVERY_CURVES.register("q", lambda m, s: 0.5 * math.erfc(-m / (s * math.sqrt(2.0))))
DELIVERY_CURVES.register("step", lambda m, s: 1.0 if m >= 0.0 else 0.0)


@dataclass(frozen=True)
class LinkBudget:
    """Realistic-channel link budget between two points (all dB quantities 0 when a part is disabled).

    Attributes:
        distance_m: geometric distance.
        path_loss_db: log-distance loss, PL0 + 10 n log10(max(d * scale, 1 m) / 1 m).
        walls: building walls crossed by the line of sight.
        inside_m: metres of the line of sight inside buildings.
        shadowing_db: per_wall_db * walls + per_m_db * inside_m * scale.
        margin_db: tx power - path loss - shadowing - sensitivity (disabled parts count 0 dB).
        delivery_probability: delivery curve at the margin, times (1 - loss).
    """

    distance_m: float
    path_loss_db: float
    walls: int
    inside_m: float
    shadowing_db: float
    margin_db: float
    delivery_probability: float


class Channel:
    """Delivery model between a sender and a receiver position; ``ideal`` delivers everything at once."""

    def __init__(self, cfg: ChannelConfig, footprints: Footprints, ideal: bool) -> None:
        self.cfg = cfg
        self.footprints = footprints
        self.ideal = ideal or cfg.model == "ideal"
        self._curve = DELIVERY_CURVES.get(cfg.path_loss.curve)

    def link_budget(self, tx: Sequence[float], rx: Sequence[float]) -> LinkBudget:
        """Budget of the realistic model between world points ``tx`` and ``rx`` (ignores ``ideal``)."""
        pl_cfg, sh_cfg = self.cfg.path_loss, self.cfg.shadowing
        d = math.hypot(rx[0] - tx[0], rx[1] - tx[1])
        pl = 0.0
        if pl_cfg.enabled:
            pl = pl_cfg.reference_loss_db + 10.0 * pl_cfg.exponent * math.log10(
                max(d * pl_cfg.distance_scale, 1.0)
            )
        walls, inside, sh = 0, 0.0, 0.0
        if sh_cfg.enabled and len(self.footprints):
            n, ins = self.footprints.crossings(np.array([tx], dtype=float), np.array([rx], dtype=float))
            walls, inside = int(n[0]), float(ins[0])
            sh = sh_cfg.per_wall_db * walls + sh_cfg.per_m_db * inside * pl_cfg.distance_scale
        margin = pl_cfg.tx_power_dbm - pl - sh - pl_cfg.sensitivity_dbm
        p = self._curve(margin, pl_cfg.curve_scale_db)
        return LinkBudget(d, pl, walls, inside, sh, margin, p * (1.0 - self.cfg.loss))

    def transmit(
        self, gen_time_s: float, tx: Sequence[float], rx: Sequence[float], rng: np.random.Generator
    ) -> float | None:
        """Arrival time of one message, or None if lost. Realistic: draws two uniforms (delivery, jitter)."""
        if self.ideal:
            return gen_time_s
        u = rng.random(2)
        if u[0] >= self.link_budget(tx, rx).delivery_probability:
            return None
        lat = self.cfg.latency
        delay = lat.fixed_s + lat.jitter_s * float(u[1]) if lat.enabled else 0.0
        return gen_time_s + delay


Extrapolator = Callable[[V2VMessage, "V2VMessage | None", float, float], tuple[float, float]]
EXTRAPOLATIONS: Registry[Extrapolator] = Registry("V2V extrapolation")
"""(latest message, previous message from the same sender or None, time, rear-axle offset) -> the
sender's body centre (world) at that time."""


def _hold(msg: V2VMessage, prev: V2VMessage | None, t: float, off: float) -> tuple[float, float]:
    return body_centre_from_rear_axle(msg.x_m, msg.y_m, msg.heading_rad, off)


def _cv(msg: V2VMessage, prev: V2VMessage | None, t: float, off: float) -> tuple[float, float]:
    tau = t - msg.gen_time_s
    x = msg.x_m + msg.speed_mps * tau * math.cos(msg.heading_rad)
    y = msg.y_m + msg.speed_mps * tau * math.sin(msg.heading_rad)
    return body_centre_from_rear_axle(x, y, msg.heading_rad, off)


def _ctrv(msg: V2VMessage, prev: V2VMessage | None, t: float, off: float) -> tuple[float, float]:
    if prev is None or msg.gen_time_s - prev.gen_time_s <= _EPS_S:
        return _cv(msg, prev, t, off)
    omega = wrap_angle_f(msg.heading_rad - prev.heading_rad) / (msg.gen_time_s - prev.gen_time_s)
    tau = t - msg.gen_time_s
    if abs(omega * tau) < 1e-6:
        return _cv(msg, prev, t, off)
    h0, h1 = msg.heading_rad, msg.heading_rad + omega * tau
    rad = msg.speed_mps / omega
    x = msg.x_m + rad * (math.sin(h1) - math.sin(h0))
    y = msg.y_m - rad * (math.cos(h1) - math.cos(h0))
    return body_centre_from_rear_axle(x, y, h1, off)


def _travel_m(v0: float, a: float, tau: float) -> float:
    """Distance covered in ``tau`` s (negative: backwards in time) from speed ``v0`` at constant
    acceleration ``a``; the vehicle never reverses, so the speed stays 0 once it reaches 0 (a stop)."""
    if a != 0.0 and v0 + a * tau < 0.0:
        tau = -v0 / a
    return v0 * tau + 0.5 * a * tau * tau


def _acceleration(msg: V2VMessage, prev: V2VMessage | None) -> float:
    """Speed change per second between the last two messages of a sender (0 without a previous one)."""
    if prev is None or msg.gen_time_s - prev.gen_time_s <= _EPS_S:
        return 0.0
    return (msg.speed_mps - prev.speed_mps) / (msg.gen_time_s - prev.gen_time_s)


def _ca(msg: V2VMessage, prev: V2VMessage | None, t: float, off: float) -> tuple[float, float]:
    s = _travel_m(msg.speed_mps, _acceleration(msg, prev), t - msg.gen_time_s)
    x = msg.x_m + s * math.cos(msg.heading_rad)
    y = msg.y_m + s * math.sin(msg.heading_rad)
    return body_centre_from_rear_axle(x, y, msg.heading_rad, off)


def _se2_factors(w: float) -> tuple[float, float]:
    """(sin w / w, (1 - cos w) / w), the SE(2) exponential's translation factors (series near 0)."""
    if abs(w) < 1e-6:
        return 1.0 - w * w / 6.0, 0.5 * w
    return math.sin(w) / w, (1.0 - math.cos(w)) / w


def _twist(msg: V2VMessage, prev: V2VMessage | None, t: float, off: float) -> tuple[float, float]:
    if t == msg.gen_time_s:  # the motion below is the identity at the message's own time
        return body_centre_from_rear_axle(msg.x_m, msg.y_m, msg.heading_rad, off)
    if prev is not None and t == prev.gen_time_s:  # and carries the message back onto the previous one
        return body_centre_from_rear_axle(prev.x_m, prev.y_m, prev.heading_rad, off)
    # Rigid-body pose of each message: body centre + heading.
    cx, cy = body_centre_from_rear_axle(msg.x_m, msg.y_m, msg.heading_rad, off)
    if prev is None or msg.gen_time_s - prev.gen_time_s <= _EPS_S:
        return _ca(msg, prev, t, off)
    px, py = body_centre_from_rear_axle(prev.x_m, prev.y_m, prev.heading_rad, off)
    dt = msg.gen_time_s - prev.gen_time_s
    a = _acceleration(msg, prev)
    moved_m = 0.5 * (msg.speed_mps + prev.speed_mps) * dt
    if moved_m < 1e-4:
        return _ca(msg, prev, t, off)
    # Relative pose prev -> msg in prev's body axes, and its twist (SE(2) logarithm), per metre moved.
    ch, sh = math.cos(prev.heading_rad), math.sin(prev.heading_rad)
    gx, gy = cx - px, cy - py
    bx, by = ch * gx + sh * gy, -sh * gx + ch * gy
    w = wrap_angle_f(msg.heading_rad - prev.heading_rad)
    fa, fb = _se2_factors(w)
    det = fa * fa + fb * fb
    ux, uy = (fa * bx + fb * by) / det, (-fb * bx + fa * by) / det
    # Same twist carried on for the distance travelled at constant acceleration from the latest message.
    f = _travel_m(msg.speed_mps, a, t - msg.gen_time_s) / moved_m
    ga, gb = _se2_factors(w * f)
    ex, ey = f * (ga * ux - gb * uy), f * (gb * ux + ga * uy)
    cm, sm = math.cos(msg.heading_rad), math.sin(msg.heading_rad)
    return cx + cm * ex - sm * ey, cy + sm * ex + cm * ey


EXTRAPOLATIONS.register("hold", _hold)
EXTRAPOLATIONS.register("ca", _ca)
EXTRAPOLATIONS.register("twist", _twist)
EXTRAPOLATIONS.register("cv", _cv)
EXTRAPOLATIONS.register("ctrv", _ctrv)


class CoopObservation(NamedTuple):
    """Cooperative view of one target from one ego at one frame.

    Attributes:
        received_new: a message from the target arrived since the previous frame.
        age_s: frame time - generation time of the latest held message (NaN if none held).
        centre_ego: (bx, by) of the extrapolated target body centre (NaN if none held or too old).
        d_m, theta_rad: eq. (7) of ``centre_ego``.
        previous_centre_ego: the same message carried to the previous frame's time and put in the
            ego's body frame of that frame (the ego knows its own past pose), so that relative motion
            over the frame interval comes from one message and one motion model (NaN when not asked
            for, or when ``centre_ego`` is NaN).
    """

    received_new: bool
    age_s: float
    centre_ego: tuple[float, float]
    d_m: float
    theta_rad: float
    previous_centre_ego: tuple[float, float] = (math.nan, math.nan)


class V2VNetwork:
    """All vehicles' radios in one run: equipment, schedules, in-flight messages, receiver inboxes."""

    def __init__(
        self,
        cfg: V2VConfig,
        footprints: Footprints,
        vehicle_ids: Sequence[str],
        rng: np.random.Generator,
        ideal: bool,
    ) -> None:
        """Draws, from ``rng`` in this order: equipment (one uniform per vehicle), broadcast phases (one
        uniform per vehicle); later, the channel's draws per transmitted message."""
        self.cfg = cfg
        self.ids = tuple(vehicle_ids)
        self.rng = rng
        self.channel = Channel(cfg.channel, footprints, ideal)
        self.extrapolate = EXTRAPOLATIONS.get(cfg.extrapolation)
        self.equipped = draw_equipment(self.ids, cfg.penetration, rng)
        self._phase = dict(zip(self.ids, rng.random(len(self.ids)).tolist(), strict=True))
        self._period = 1.0 / cfg.rate_hz
        self._next_tx: dict[str, float] = {}
        self._pending: list[tuple[float, str, V2VMessage]] = []
        self._latest: dict[tuple[str, str], V2VMessage] = {}
        self._previous: dict[tuple[str, str], V2VMessage] = {}
        self._new: set[tuple[str, str]] = set()
        self._last_time = -math.inf

    def can_receive(self, receiver: str) -> bool:
        """Whether ``receiver`` has a radio (always True when receivers need no equipment)."""
        return self.equipped.get(receiver, False) or not self.cfg.receiver_must_be_equipped

    def due(self, time_s: float, present: Sequence[str]) -> bool:
        """Whether :meth:`step` at ``time_s`` with vehicles ``present`` would do anything: a broadcast
        falls due, a present sender has no schedule yet, or a message in flight arrives. Steps for
        which it is False may be skipped (the result of later steps is the same)."""
        if self.channel.ideal or time_s <= self._last_time + _EPS_S:
            return False
        t = time_s + 1e-6  # conservative: a caller's predicted step time may be off by rounding
        for sender in present:
            if self.equipped.get(sender, False):
                nxt = self._next_tx.get(sender)
                if nxt is None or nxt <= t:
                    return True
        return any(arrival <= t for arrival, _, _ in self._pending)

    def step(self, snap: Snapshot) -> None:
        """Advance to ``snap.time_s`` (a sim step): generate due broadcasts, push them through the
        channel, deliver arrivals. Idempotent for a time already processed. Does nothing on the ideal
        channel, whose messages are generated at the perception frames (:meth:`frame`)."""
        t = snap.time_s
        if self.channel.ideal or t <= self._last_time + _EPS_S:
            return
        self._last_time = t
        present = {vid: k for k, vid in enumerate(snap.ids)}
        for sender in self.ids:
            if not self.equipped[sender] or sender not in present:
                continue
            nxt = self._next_tx.setdefault(sender, t + self._phase[sender] * self._period)
            if nxt > t + _EPS_S:
                continue
            self._next_tx[sender] = nxt + self._period * (math.floor((t - nxt) / self._period + _EPS_S) + 1)
            self._broadcast(snap, present, sender)
        self._deliver(t)

    def frame(self, snap: Snapshot) -> None:
        """Bring the inboxes to a perception frame at ``snap.time_s``. Realistic channel: as :meth:`step`.
        Ideal channel (the paper's abstraction: received within the temporal resolution of the
        perception pipeline, no delay, loss or synchronization error): every equipped sender's state at
        this frame reaches every receiver now. Idempotent for a time already processed."""
        if not self.channel.ideal:
            self.step(snap)
            return
        t = snap.time_s
        if t <= self._last_time + _EPS_S:
            return
        self._last_time = t
        ids = snap.ids[: snap.n_tracked]  # parked and waiting vehicles carry no radio
        xs, ys, hs, vs = (
            snap.x_m.tolist(),
            snap.y_m.tolist(),
            snap.heading_rad.tolist(),
            snap.speed_mps.tolist(),
        )
        off = self.cfg.rear_axle_offset_m
        for k, sender in enumerate(ids):
            if not self.equipped.get(sender, False):
                continue
            xr, yr = rear_axle_position(xs[k], ys[k], hs[k], off)
            msg = V2VMessage(sender, t, xr, yr, hs[k], vs[k], t)
            for receiver in ids:
                if receiver != sender and self.can_receive(receiver):
                    self._store(receiver, msg)

    def _broadcast(self, snap: Snapshot, present: dict[str, int], sender: str) -> None:
        """One message of ``sender`` carrying its state in ``snap``, through the channel to every
        receiver present (in flight until its arrival time)."""
        t = snap.time_s
        k = present[sender]
        h = float(snap.heading_rad[k])
        tx = (float(snap.x_m[k]), float(snap.y_m[k]))
        xr, yr = rear_axle_position(tx[0], tx[1], h, self.cfg.rear_axle_offset_m)
        for receiver in self.ids:
            if receiver == sender or receiver not in present or not self.can_receive(receiver):
                continue
            j = present[receiver]
            rx = (float(snap.x_m[j]), float(snap.y_m[j]))
            arrival = self.channel.transmit(t, tx, rx, self.rng)
            if arrival is not None:
                msg = V2VMessage(sender, t, xr, yr, h, float(snap.speed_mps[k]), arrival)
                self._pending.append((arrival, receiver, msg))

    def _deliver(self, t: float) -> None:
        """Move the messages arrived by ``t`` into the receivers' inboxes (newest per sender kept)."""
        keep = []
        for arrival, receiver, msg in self._pending:
            if arrival > t + _EPS_S:
                keep.append((arrival, receiver, msg))
                continue
            self._store(receiver, msg)
        self._pending = keep

    def _store(self, receiver: str, msg: V2VMessage) -> None:
        """Put ``msg`` in ``receiver``'s inbox if newer than the held one (that one becomes the previous)."""
        key = (receiver, msg.sender_id)
        cur = self._latest.get(key)
        if cur is None or msg.gen_time_s > cur.gen_time_s:
            if cur is not None:
                self._previous[key] = cur
            self._latest[key] = msg
            self._new.add(key)

    def observe(
        self,
        snap: Snapshot,
        receiver: str,
        sender: str,
        max_age_s: float,
        previous: tuple[float, tuple[float, float, float]] | None = None,
        receiver_pose: tuple[float, float, float] | None = None,
    ) -> CoopObservation:
        """Cooperative features of ``sender`` as seen by ``receiver`` at ``snap.time_s`` (clears the
        "new message" flag of the pair). ``previous``: (time_s, receiver pose (x, y, heading)) of the
        previous frame, for :attr:`CoopObservation.previous_centre_ego`; ``receiver_pose``: the receiver's
        (x, y, heading) in ``snap`` when the caller has it at hand (else read from ``snap``)."""
        key = (receiver, sender)
        new = key in self._new
        self._new.discard(key)
        msg = self._latest.get(key)
        nan2 = (math.nan, math.nan)
        if msg is None:
            return CoopObservation(new, math.nan, nan2, math.nan, math.nan)
        t = snap.time_s
        age = t - msg.gen_time_s
        if age > max_age_s + _EPS_S:
            return CoopObservation(new, age, nan2, math.nan, math.nan)
        prev_msg, off = self._previous.get(key), self.cfg.rear_axle_offset_m
        cx, cy = self.extrapolate(msg, prev_msg, t, off)
        if receiver_pose is None:
            e = snap.index(receiver)
            receiver_pose = (float(snap.x_m[e]), float(snap.y_m[e]), float(snap.heading_rad[e]))
        bx, by = world_to_ego_xy(*receiver_pose, cx, cy)
        d, th = range_bearing_xy(bx, by)
        prev_b = nan2
        if previous is not None:
            t0, (ex, ey, eh) = previous
            px, py = self.extrapolate(msg, prev_msg, t0, off)
            pbx, pby = world_to_ego_xy(ex, ey, eh, px, py)
            prev_b = (float(pbx), float(pby))
        return CoopObservation(new, age, (float(bx), float(by)), float(d), float(th), prev_b)
