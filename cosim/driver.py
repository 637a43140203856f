"""Driver model of eq. (1) and the evasive brake-and-yield manoeuvre used for near misses.

Interpretation of eq. (1), ``a_i(t) = N(a_mu, sigma_a^2) * (1 - v_i(t) / v_max)``:
    * the Gaussian factor ``eps_k ~ N(a_mu, sigma_a^2)`` is drawn once per sensor frame k (all draws of a
      run are made up front from the run's driver generator, which is equivalent and lets the sampler
      plan the encounter);
    * the factor ``(1 - v / v_max)`` is evaluated every SUMO step with the current speed, so the speed
      relaxes towards ``v_max`` (and slows down if above it);
    * integration is explicit Euler with the SUMO step: ``v[n+1] = max(0, v[n] + eps_k (1 - v[n]/v_max) dt)``.
SUMO receives ``v[n]`` through ``vehicle.setSpeed`` with speed mode 32 (all safety checks off) and moves
the vehicle by ``v[n] * dt`` in step n (its default Euler position update), so the profile computed
here is exactly what SUMO drives.

A near-miss vehicle brakes at constant deceleration from ``start_s``, stands still for ``pause_s`` and
then drives on with eq. (1) again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from sightline.core.kernel_cache import KERNEL_CACHE

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BrakePlan:
    """Evasive manoeuvre: constant deceleration from ``start_s``, then a standstill of ``pause_s``."""

    start_s: float
    decel_mps2: float
    pause_s: float


@dataclass(frozen=True)
class DriverParams:
    """Per-vehicle parameters sampled for a run (eq. 1)."""

    v_max_mps: float
    a_mu_mps2: float
    sigma_a_mps2: float
    v_init_mps: float


def draw_frame_accelerations(params: DriverParams, n_frames: int, rng: np.random.Generator) -> FloatArray:
    """The per-frame Gaussian factors ``eps_k ~ N(a_mu, sigma_a^2)``, shape (n_frames,), m/s²."""
    return np.asarray(rng.normal(params.a_mu_mps2, params.sigma_a_mps2, size=n_frames), dtype=np.float64)


@njit(cache=KERNEL_CACHE)
def _eq1_steps(
    v: FloatArray,
    cur: float,
    n_from: int,
    n_to: int,
    eps: FloatArray,
    substeps: int,
    v_max: float,
    dt_s: float,
) -> float:
    """Eq. (1) Euler steps ``n_from .. n_to - 1`` from speed ``cur``: fills ``v[n + 1]``, returns the last.

    The arithmetic is exactly ``max(0, cur + eps_k * (1 - cur / v_max) * dt)`` per step (same operations
    in the same order), one frame's factor at a time; compiled (numba, no fast-math), so IEEE doubles
    as in Python.
    """
    last_frame = len(eps) - 1
    n = n_from
    while n < n_to:
        k = n // substeps
        e = eps[k if k < last_frame else last_frame]
        stop = (k + 1) * substeps
        if stop > n_to or k >= last_frame:
            stop = n_to
        for m in range(n + 1, stop + 1):
            cur = cur + e * (1.0 - cur / v_max) * dt_s
            if not cur > 0.0:
                cur = 0.0
            v[m] = cur
        n = stop
    return cur


@njit(cache=KERNEL_CACHE)
def _first_step_at(t_s: float, n_from: int, n_to: int, dt_s: float) -> int:
    """Smallest step ``n`` in ``[n_from, n_to)`` with ``n * dt_s >= t_s`` (``n_to`` if none)."""
    n = max(n_from, int(t_s / dt_s) - 1)
    while n > n_from and (n - 1) * dt_s >= t_s:
        n -= 1
    while n < n_to and n * dt_s < t_s:
        n += 1
    return min(n, n_to)


@njit(cache=KERNEL_CACHE)
def _brake_tail(
    v: FloatArray,
    cur: float,
    n_on: int,
    n_steps: int,
    eps: FloatArray,
    v_max_mps: float,
    dt_s: float,
    substeps: int,
    decel_mps2: float,
    pause_s: float,
) -> None:
    """Steps from the brake onset ``n_on`` on: decelerate to standstill, pause, then eq. (1) again."""
    end = n_steps - 1
    dv = decel_mps2 * dt_s
    n = n_on
    while True:  # the brake step is taken at the onset even when the vehicle already stands still
        cur = cur - dv
        if not cur > 0.0:
            cur = 0.0
        v[n + 1] = cur
        if cur == 0.0:
            break
        n += 1
        if n >= end:
            return
    # standstill reached in step n: the brake steps go on (at 0) until the pause is over
    resume = _first_step_at(n * dt_s + pause_s, n + 1, end, dt_s)
    for m in range(n + 2, resume + 1):
        v[m] = 0.0
    _eq1_steps(v, 0.0, resume, end, eps, substeps, v_max_mps, dt_s)


class ProfileBuilder:
    """The eq. (1) speed profile without a brake, computed on demand: the speeds commanded in steps
    0..n_steps-1 (m/s, ``v[0] = v_init``), of which ``prefix(m)`` returns the first ``m``."""

    def __init__(
        self, params: DriverParams, eps_mps2: FloatArray, n_steps: int, dt_s: float, substeps: int
    ) -> None:
        self.params = params
        self.n_steps = n_steps
        self._eps = np.ascontiguousarray(eps_mps2, dtype=np.float64)
        self._v = np.zeros(n_steps)
        if n_steps:
            self._v[0] = params.v_init_mps
        self._cur = params.v_init_mps
        self._dt = dt_s
        self._substeps = substeps
        self._done = 0  # speeds v[0 .. _done] are known

    def prefix(self, m: int) -> FloatArray:
        m = min(m, self.n_steps)
        if m - 1 > self._done:
            p = self.params
            self._cur = _eq1_steps(
                self._v, self._cur, self._done, m - 1, self._eps, self._substeps, p.v_max_mps, self._dt
            )
            self._done = m - 1
        return self._v[:m].copy()


def brake_profiles(
    params: DriverParams,
    eps_mps2: FloatArray,
    base_mps: FloatArray,
    dt_s: float,
    substeps: int,
    onsets_s: FloatArray,
    decel_mps2: float,
    pause_s: float,
) -> FloatArray:
    """The speed profile with ``BrakePlan(onset, decel, pause)`` for each onset, shape (J, len(base_mps)).

    ``base_mps`` must be the brake-free profile of the same vehicle (:class:`ProfileBuilder`): a braking
    profile equals it up to the onset step, so only the steps from there on are computed.
    """
    n_steps = len(base_mps)
    out = np.empty((len(onsets_s), n_steps), dtype=np.float64)
    if n_steps == 0:
        return out
    eps = np.ascontiguousarray(eps_mps2, dtype=np.float64)
    end = n_steps - 1
    out[:] = base_mps
    for j, t_on in enumerate(onsets_s.tolist()):
        n_on = _first_step_at(t_on, 0, end, dt_s)
        if n_on < end:
            v = out[j]
            _brake_tail(
                v, float(v[n_on]), n_on, n_steps, eps, params.v_max_mps, dt_s, substeps, decel_mps2, pause_s
            )
    return out


def distance_travelled(speeds_mps: FloatArray, dt_s: float) -> FloatArray:
    """Distance covered by the end of each step, shape like ``speeds_mps``: ``dt * cumsum(v)``."""
    return np.cumsum(speeds_mps) * dt_s
