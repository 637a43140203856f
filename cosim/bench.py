"""Benchmarks of the co-simulation (printed figures, never asserted in tests).

The reference is a bare libsumo loop over the same runs: reload the network, insert the same two
vehicles, step as many times as the real run took, read their positions. Both are measured in the
same process on the same blocks of runs, one loop right after the other, and each block keeps its
fastest of ``repeat`` passes per loop, so the ratio compares like with like; by wall time (what a user
waits) and by process CPU time.

Why blocks: on a shared machine the neighbours' load comes and goes within seconds. Timed as whole
passes (several seconds each), a burst that lands on one loop's pass and not on the other's moved the
ratio of the same code between 0.34 and 0.47 from one invocation to the next; timed per block (a
fraction of a second, both loops back to back), a burst spoils one block of one pass, which the other
passes of that block replace.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sightline.cosim.config import SimulateConfig
from sightline.cosim.networks import NetworkSource
from sightline.cosim.runner import SimContext, plan_run, run_generators, simulate_run, sumo_step_s
from sightline.cosim.session import SumoSession, VehicleSpec


@dataclass(frozen=True)
class SimBench:
    """Figures of one simulate benchmark."""

    network: str
    runs: int
    sensing: bool
    sim_steps: int
    simulate_s: float
    reference_s: float
    failed_runs: int = 0
    """Runs whose status is not ``ok``: the figures mean nothing unless this is 0."""
    simulate_cpu_s: float = float("nan")
    reference_cpu_s: float = float("nan")
    """The same passes' process CPU time (best of ``repeat`` each): on a shared machine the time the
    neighbours take shows in the wall clock but not here, so the CPU ratio moves less between sittings."""

    @property
    def simulate_runs_per_s(self) -> float:
        return self.runs / self.simulate_s

    @property
    def reference_runs_per_s(self) -> float:
        return self.runs / self.reference_s

    @property
    def ratio(self) -> float:
        """simulate runs/s divided by bare-reference runs/s (1.0 = no overhead)."""
        return self.simulate_runs_per_s / self.reference_runs_per_s

    @property
    def cpu_ratio(self) -> float:
        """:attr:`ratio` by process CPU time instead of wall time."""
        return self.reference_cpu_s / self.simulate_cpu_s

    def as_dict(self) -> dict[str, float | int | str | bool]:
        return {
            "network": self.network,
            "runs": self.runs,
            "sensing": self.sensing,
            "sim_steps": self.sim_steps,
            "simulate_s": self.simulate_s,
            "reference_s": self.reference_s,
            "simulate_runs_per_s": self.simulate_runs_per_s,
            "reference_runs_per_s": self.reference_runs_per_s,
            "ratio": self.ratio,
            "simulate_cpu_s": self.simulate_cpu_s,
            "reference_cpu_s": self.reference_cpu_s,
            "cpu_ratio": self.cpu_ratio,
            "failed_runs": self.failed_runs,
        }


def bare_run(
    session: SumoSession, vehicles: list[VehicleSpec], speeds_mps: dict[str, float], n_steps: int
) -> None:
    """The reference loop: reload, insert, then ``n_steps`` bare libsumo steps reading positions."""
    session.reload()
    session.insert(vehicles)
    ts = session.ts
    ts.simulationStep()
    session.set_speeds(speeds_mps)
    get_position = ts.vehicle.getPosition
    get_ids = ts.vehicle.getIDList
    for _ in range(n_steps):
        ts.simulationStep()
        for vid in get_ids():
            get_position(vid)


BLOCK_RUNS = 20
"""Runs per timed block (see the module docstring): about 0.1-0.5 s of each loop."""


def bench_simulate(
    src: NetworkSource,
    config: SimulateConfig,
    runs: int,
    seed: int,
    sensing: bool,
    repeat: int = 3,
    block_runs: int = BLOCK_RUNS,
) -> SimBench:
    """Time ``runs`` simulate runs (planning, driving, checks, frames, sensors if asked) vs the bare loop.

    ``repeat`` passes go over the runs in blocks of ``block_runs``: each block is simulated, then run
    in the bare loop. Per block and loop the fastest pass counts (best-of-k, per block: the slow passes
    measure the neighbours, not the code); the times are those minima summed over the blocks.
    """
    ctx = SimContext.create(src, config, seed, sensing)
    if sensing:
        from sightline.sensors.pipeline import warm_up

        warm_up()  # the compiled kernels' one-off load, outside the timed loop
    dt = sumo_step_s(config)
    with ctx.session() as session:
        simulate_run(ctx, session, 0)  # warm-up: imports and first load
        results = [simulate_run(ctx, session, i) for i in range(runs)]
        steps = [max(1, round(r.run.get("duration_s", 0.0) / dt)) for r in results]
        bare = []
        for i, n in enumerate(steps):
            plan = plan_run(ctx, run_generators(seed, i))
            specs = [
                VehicleSpec(v.id, v.path.edges, v.path.depart_lane, v.depart_pos_m) for v in plan.vehicles
            ]
            bare.append((specs, {v.id: float(v.speeds_mps[0]) for v in plan.vehicles}, n))
        size = max(1, block_runs)
        blocks = [range(b, min(b + size, runs)) for b in range(0, runs, size)]
        # per block: fastest (wall, cpu) of the simulate loop, then of the bare loop
        best = np.full((len(blocks), 4), np.inf)
        for _ in range(max(1, repeat)):
            for b, block in enumerate(blocks):
                t0, c0 = time.perf_counter(), time.process_time()
                for i in block:
                    simulate_run(ctx, session, i)
                t1, c1 = time.perf_counter(), time.process_time()
                for i in block:
                    bare_run(session, *bare[i])
                t2, c2 = time.perf_counter(), time.process_time()
                best[b] = np.minimum(best[b], (t1 - t0, c1 - c0, t2 - t1, c2 - c1))
    simulate_s, simulate_cpu_s, reference_s, reference_cpu_s = (float(v) for v in best.sum(axis=0))
    failed = sum(r.run.get("status") != "ok" for r in results)
    return SimBench(
        src.name, runs, sensing, sum(steps), simulate_s, reference_s, failed, simulate_cpu_s, reference_cpu_s
    )
