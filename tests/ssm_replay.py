"""Runs replayed in SUMO's own ``sumo`` binary (TraCI) with the SSM device on both cars, and our SSM
measures (cosim/conflicts.py) of the same states, per run and per SUMO step.

Used by tests/test_conflicts.py on a small sample, and at scale from the command line::

    PYTHONPATH=. python -m tests.ssm_replay cross4:7:200 tjunction:3:200 --out agreement.json

Each record: the encounter kind (``turning`` crossings: one path's heading changes by more than
30 degrees inside the junction), the crossing angle, both labels (ours from the run row, SSM's from its
logged minimum TTC, PET and maximum DRAC with the same thresholds), both minimum TTCs and PETs, and the
per-step TTC pairs where both are defined.
"""

from __future__ import annotations

import argparse
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np


def _logged(conflict: ET.Element, tag: str) -> float | None:
    """The value SSM logged under ``tag`` for one conflict, None where it logged none ("NA")."""
    el = conflict.find(tag)
    value = None if el is None else el.get("value")
    return None if value in (None, "NA") else float(str(value))


def _span(conflict: ET.Element, tag: str) -> list[float]:
    el = conflict.find(tag)
    if el is None:
        return []
    return [math.nan if x == "NA" else float(x) for x in str(el.get("values", "")).split()]


def _turn_deg(path: Any) -> float:
    """Heading change of ``path`` over its internal (junction) lanes, in degrees."""
    starts = np.asarray(path.lane_starts_m)
    ends = np.append(starts[1:], path.length_m)
    h = np.unwrap(path.heading_rad)
    total = 0.0
    for lane, s0, s1 in zip(path.lanes, starts, ends, strict=True):
        if lane.startswith(":"):
            i0, i1 = np.searchsorted(path.s_m, [s0, s1 - 1e-9])
            total += float(h[min(i1, len(h) - 1)] - h[i0])
    return abs(math.degrees(total))


def encounter_class(plan: Any) -> str:
    """``following``, ``merging``, ``crossing`` (both straight), ``turning`` (a crossing where one path
    turns by more than 30 degrees in the junction) or ``crossing_shared_lanes`` (a pair the path finder
    calls crossing although the two paths run on common lanes for a while: helsinki_kamppi)."""
    kind = str(plan.pair.kind)
    if kind != "crossing":
        return kind
    a, b = (v.path for v in plan.vehicles)
    if set(a.lanes) & set(b.lanes):
        return "crossing_shared_lanes"
    turns = [_turn_deg(v.path) for v in plan.vehicles]
    return "turning" if max(turns) > 30.0 else "crossing"


def replay(
    net: str, seed: int, runs: int, folder: Path, first_run: int = 0, config: Any = None
) -> list[dict[str, Any]]:
    """Replay ``runs`` runs of ``net`` (seed ``seed``, ``config`` or the default SimulateConfig) in the
    ``sumo`` binary with SSM; one record each."""
    import traci

    import sightline.cosim.runner as runner_mod
    import sightline.cosim.session as session_mod
    from sightline.cosim.config import SimulateConfig
    from sightline.cosim.networks import resolve_network
    from sightline.cosim.runner import SimContext, simulate_run, sumo_step_s

    cfg = config if config is not None else SimulateConfig()
    veh = cfg.scenario.vehicle
    dt = sumo_step_s(cfg)
    ctx = SimContext.create(resolve_network(net), cfg, seed, sensing=False)
    captured: dict[str, Any] = {}
    original = runner_mod._conflict_measures

    def capture(c: Any, plan: Any, s: Any, v: Any, d: float) -> Any:
        m = original(c, plan, s, v, d)
        captured.update(plan=plan, measures=m, n=s.shape[1])
        return m

    old_lib = session_mod._libsumo
    session_mod._libsumo = lambda: traci  # type: ignore[assignment]
    runner_mod._conflict_measures = capture  # type: ignore[assignment]
    records: list[dict[str, Any]] = []
    try:
        for run in range(first_run, first_run + runs):
            out = folder / f"{net}-{seed}-{run}.xml"
            extra = ["--device.ssm.probability", "1", "--device.ssm.file", str(out)]
            extra += ["--device.ssm.measures", "TTC DRAC PET", "--device.ssm.range", "100"]
            extra += ["--device.ssm.trajectories", "true"]
            captured.clear()
            with session_mod.SumoSession(
                ctx.network.net_file, dt, veh.length_m, veh.width_m, veh.height_m, extra
            ) as s:
                row = simulate_run(ctx, s, run).run
            if row["status"] != "ok" or "plan" not in captured:
                records.append({"net": net, "seed": seed, "run": run, "status": row["status"]})
                continue
            records.append(_record(net, seed, run, row, captured, out, cfg, dt))
    finally:
        session_mod._libsumo = old_lib  # type: ignore[assignment]
        runner_mod._conflict_measures = original  # type: ignore[assignment]
    return records


def _record(
    net: str, seed: int, run: int, row: dict[str, Any], cap: dict[str, Any], out: Path, cfg: Any, dt: float
) -> dict[str, Any]:
    conflicts = list(ET.parse(out).getroot())
    ttc = [x for c in conflicts if (x := _logged(c, "minTTC")) is not None]
    pet = [x for c in conflicts if (x := _logged(c, "PET")) is not None]
    drac = [x for c in conflicts if (x := _logged(c, "maxDRAC")) is not None]
    ssm_ttc = min(ttc) if ttc else math.nan
    ssm_pet = min(pet) if pet else math.nan
    ssm_drac = max(drac) if drac else math.nan
    near = cfg.conflicts.crossed(ssm_ttc, ssm_pet, ssm_drac)
    ssm_kind = "collision" if row["collision"] else ("near_miss" if near else "safe")
    ours = np.asarray(cap["measures"].ttc_s)
    times = (np.arange(len(ours)) + 1.0) * dt
    pairs: list[tuple[float, float, float]] = []
    for c in conflicts:
        for t, x in zip(_span(c, "timeSpan"), _span(c, "TTCSpan"), strict=False):
            k = round(t / dt) - 1
            if (
                0 <= k < len(ours)
                and abs(times[k] - t) < 1e-6
                and math.isfinite(x)
                and math.isfinite(ours[k])
            ):
                pairs.append((t, x, float(ours[k])))
    plan = cap["plan"]
    return {
        "net": net,
        "seed": seed,
        "run": run,
        "status": "ok",
        "dt_s": dt,
        "encounter": encounter_class(plan),
        "braked": any(not math.isnan(row[f"v{i}_brake_time_s"]) for i in (0, 1)),
        "kind": str(row["kind"]),
        "ssm_kind": ssm_kind,
        "min_ttc_s": row["min_ttc_s"],
        "ssm_min_ttc_s": ssm_ttc,
        "pet_s": row["pet_s"],
        "ssm_pet_s": ssm_pet,
        "ttc_pairs": pairs,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("specs", nargs="+", help="net:seed:runs")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--work", type=Path, default=Path("/tmp/ssm_replay"))
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    records: list[dict[str, Any]] = []
    for spec in args.specs:
        net, seed, runs = spec.split(":")
        records += replay(net, int(seed), int(runs), args.work)
        args.out.write_text(json.dumps(records))
    for cls, row in summarise(records).items():
        print(cls, json.dumps(row))


def summarise(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Per encounter class: runs, labels agreeing, per-step TTC |diff| (median, max, share within one
    step), minimum-TTC and PET |diff| (max)."""
    table: dict[str, Any] = {}
    ok = [r for r in records if r.get("status") == "ok"]
    dt = max((r["dt_s"] for r in ok), default=0.0)
    for cls in [*sorted({r["encounter"] for r in ok}), "all"]:
        rs = [r for r in ok if cls in ("all", r["encounter"])]
        d = np.array([abs(a - b) for r in rs for (_, a, b) in r["ttc_pairs"]])
        pet = np.array(
            [
                abs(r["pet_s"] - r["ssm_pet_s"])
                for r in rs
                if math.isfinite(r["pet_s"]) and math.isfinite(r["ssm_pet_s"])
            ]
        )
        pet_missing = sum(1 for r in rs if math.isfinite(r["pet_s"]) != math.isfinite(r["ssm_pet_s"]))
        table[cls] = {
            "runs": len(rs),
            "labels_agree": sum(r["kind"] == r["ssm_kind"] for r in rs),
            "ttc_steps": len(d),
            "ttc_within_step": int((d <= dt + 1e-6).sum()),
            "ttc_median_s": float(np.median(d)) if len(d) else math.nan,
            "ttc_max_s": float(d.max()) if len(d) else math.nan,
            "pet_runs": len(pet),
            "pet_within_step": int((pet <= dt + 1e-6).sum()),
            "pet_max_s": float(pet.max()) if len(pet) else math.nan,
            "pet_only_one_side": pet_missing,
        }
    return table


if __name__ == "__main__":
    main()
