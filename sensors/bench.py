"""Cost of sensor synthesis per (ego, target) pair-frame on a hand-built two-vehicle crossing.

``python -m sightline.sensors.bench`` prints ``measure()`` for noise on/off and both channels, after
:func:`sensors.pipeline.warm_up` (``sightline bench sensors`` times the whole simulate loop instead).
The scene: two QCars crossing at a block corner with ``n_buildings`` 4-edge buildings around, 37 Hz
sim steps with a sensor frame every 5th, so it counts ``on_sim_step`` (V2V) as cosim calls it.
"""

from __future__ import annotations

import math
import time

import numpy as np

from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.sensors.config import ChannelConfig, SensorsConfig, V2VConfig
from sightline.sensors.geometry import Footprints
from sightline.sensors.pipeline import SensorPipeline, warm_up
from sightline.sensors.snapshot import Snapshot


def measure(
    seconds: float = 20.0, noise: bool = True, realistic: bool = False, n_buildings: int = 9
) -> dict[str, float]:
    """Run the crossing for ``seconds`` of sim time; returns ms per pair-frame (all calls), per frame and
    per sim step (V2V only)."""
    g = math.ceil(math.sqrt(n_buildings))
    polys = [
        [(x, y), (x + 3.0, y), (x + 3.0, y + 3.0), (x, y + 3.0)]
        for x in np.arange(g) * 4.0 - 4.0 * g / 2 - 0.5
        for y in np.arange(g) * 4.0 - 4.0 * g / 2 - 0.5
    ][:n_buildings]
    fp = Footprints.from_polygons(polys)
    v2v = V2VConfig(channel=ChannelConfig(model="realistic" if realistic else "ideal"))
    ss = np.random.SeedSequence(0).spawn(2)
    pipe = SensorPipeline(
        SensorsConfig(noise=noise),
        v2v,
        fp,
        ["a", "b"],
        np.random.default_rng(ss[0]),
        np.random.default_rng(ss[1]),
    )
    dt = 1.0 / 37.0
    t_step = t_frame = 0.0
    n_frames = n_pairs = 0
    for step in range(int(seconds / dt)):
        t = step * dt
        s = (t % 16.0) - 8.0
        snap = Snapshot.build(
            t,
            ["a", "b"],
            [s, 1.0],
            [1.0, -s * 0.8],
            [0.0, -math.pi / 2],
            [1.0, 0.8],
            [QCAR_LENGTH_M] * 2,
            [QCAR_WIDTH_M] * 2,
            [QCAR_HEIGHT_M] * 2,
        )
        t0 = time.perf_counter()
        pipe.on_sim_step(snap)
        t1 = time.perf_counter()
        t_step += t1 - t0
        if step % 5 == 0:
            n_pairs += len(pipe.on_frame(snap, step // 5))
            t_frame += time.perf_counter() - t1
            n_frames += 1
    n_steps = int(seconds / dt)
    return {
        "ms_per_pair_frame": 1e3 * (t_step + t_frame) / max(n_pairs, 1),
        "ms_per_frame": 1e3 * t_frame / max(n_frames, 1),
        "ms_per_sim_step": 1e3 * t_step / max(n_steps, 1),
    }


if __name__ == "__main__":
    warm_up()
    for noise in (True, False):
        for realistic in (False, True):
            r = measure(noise=noise, realistic=realistic)
            print(
                f"noise={noise!s:5} channel={'realistic' if realistic else 'ideal':9} "
                + "  ".join(f"{k}={v:.3f}" for k, v in r.items())
            )
