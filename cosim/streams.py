"""The random streams of a run (ARCHITECTURE.md, "Randomness"): run ``i`` of seed ``S`` draws only from
``SeedSequence(S, spawn_key=(i,))``, whose children are, in order, :data:`STREAMS`."""

from __future__ import annotations

import numpy as np

STREAMS = ("scenario", "driver", "sensors", "v2v", "parked")


def run_generators(seed: int, run_id: int) -> dict[str, np.random.Generator]:
    """The independent generators of run ``run_id``: ``SeedSequence(seed, spawn_key=(run_id,))`` children."""
    children = np.random.SeedSequence(seed, spawn_key=(run_id,)).spawn(len(STREAMS))
    return {
        name: np.random.Generator(np.random.PCG64(ss)) for name, ss in zip(STREAMS, children, strict=True)
    }
