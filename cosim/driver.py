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
from numpy.typing import NDArray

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


def speed_profile(
    params: DriverParams,
    eps_mps2: FloatArray,
    n_steps: int,
    dt_s: float,
    substeps: int,
    brake: BrakePlan | None = None,
) -> FloatArray:
    """Speeds commanded in steps 0..n_steps-1, shape (n_steps,), m/s; ``v[0] = v_init``."""
    if n_steps == 0:
        return np.empty(0, dtype=np.float64)
    eps = [float(e) for e in eps_mps2]
    last_frame = len(eps) - 1
    v_max = params.v_max_mps
    v = [0.0] * n_steps
    cur = params.v_init_mps
    v[0] = cur
    stopped_at = -1.0
    for n in range(n_steps - 1):
        t = n * dt_s
        if brake is not None and t >= brake.start_s and (stopped_at < 0 or t < stopped_at + brake.pause_s):
            cur = max(0.0, cur - brake.decel_mps2 * dt_s)
            if cur == 0.0 and stopped_at < 0:
                stopped_at = t
        else:
            e = eps[min(n // substeps, last_frame)]
            cur = max(0.0, cur + e * (1.0 - cur / v_max) * dt_s)
        v[n + 1] = cur
    return np.array(v, dtype=np.float64)


def distance_travelled(speeds_mps: FloatArray, dt_s: float) -> FloatArray:
    """Distance covered by the end of each step, shape like ``speeds_mps``: ``dt * cumsum(v)``."""
    return np.cumsum(speeds_mps) * dt_s
