"""Export one simulated run as a SUMO scenario: ``.sumocfg``, ``.rou.xml``, network, polygons and FCD.

The FCD file holds the recorded sensor frames in SUMO's ``fcd-export`` format (front-bumper position,
angle in degrees clockwise from north), so sumo-gui, sumolib and SUMO's FCD tools read it.
"""

from __future__ import annotations

import itertools
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from core.tables import GT_BASE_COLUMNS, RUNS_FILE, VEHICLE_IDS
from cosim.errors import DataError
from cosim.networks import build_network, load_network
from cosim.paths import enumerate_paths
from cosim.replay import open_recording
from cosim.session import heading_rad_to_sumo_angle


def _indent_write(root: ET.Element, path: Path) -> None:
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="UTF-8", xml_declaration=True)


def export_run(data: Path, run_id: int, out: Path) -> Path:
    """Write the SUMO scenario of run ``run_id`` of folder ``data`` into ``out``; returns the .sumocfg."""
    plan = [f"{vid}_{name}" for vid in VEHICLE_IDS for name in ("route", "depart_pos_m")]
    recording = open_recording(data, ("run_id", *plan), GT_BASE_COLUMNS)
    runs = recording.files.runs
    row = runs[runs["run_id"] == run_id]
    if row.empty:
        raise DataError(f"{data / RUNS_FILE}: no run with run_id {run_id}")
    run = row.iloc[0]
    frames = recording.files.frames
    frames = frames[frames["run_id"] == run_id]
    src = recording.source
    net_file = build_network(src)
    paths = {p.id: p for p in enumerate_paths(load_network(src))}
    out.mkdir(parents=True, exist_ok=True)
    stem = f"run{run_id}"
    shutil.copyfile(net_file, out / f"{stem}.net.xml")
    poly_names = []
    for i, poly in enumerate(src.polygons):
        name = f"{stem}.buildings{i}.poly.xml"
        shutil.copyfile(poly, out / name)
        poly_names.append(name)

    vehicle = recording.config.scenario.vehicle
    routes = ET.Element("routes")
    ET.SubElement(
        routes,
        "vType",
        id="qcar",
        length=str(vehicle.length_m),
        width=str(vehicle.width_m),
        height=str(vehicle.height_m),
        minGap="0.05",
        maxSpeed="20",
        accel="20",
        decel="20",
        emergencyDecel="20",
        sigma="0",
    )
    for vid in VEHICLE_IDS:
        path = paths.get(str(run[f"{vid}_route"]))
        if path is None:
            raise DataError(f"run {run_id}: route {run[f'{vid}_route']} not in network {src.name}")
        ET.SubElement(
            routes,
            "vehicle",
            id=vid,
            type="qcar",
            depart="0",
            departLane=str(path.depart_lane),
            departPos=f"{float(run[f'{vid}_depart_pos_m']):.4f}",
            departSpeed="0",
        ).append(ET.Element("route", edges=" ".join(path.edges)))
    _indent_write(routes, out / f"{stem}.rou.xml")

    length = float(vehicle.length_m)
    fcd = ET.Element("fcd-export")
    records = frames.sort_values(["time_s", "ego_id"], kind="stable").to_dict("records")
    for time_s, group in itertools.groupby(records, key=lambda r: float(r["time_s"])):
        step = ET.SubElement(fcd, "timestep", time=f"{time_s:.3f}")
        seen: set[str] = set()
        for rec in group:
            for prefix, vid in (("ego", str(rec["ego_id"])), ("tgt", str(rec["target_id"]))):
                if vid in seen:
                    continue
                seen.add(vid)
                h = float(rec[f"{prefix}_heading_rad"])
                fx = float(rec[f"{prefix}_x_m"]) + 0.5 * length * np.cos(h)
                fy = float(rec[f"{prefix}_y_m"]) + 0.5 * length * np.sin(h)
                ET.SubElement(
                    step,
                    "vehicle",
                    id=vid,
                    x=f"{fx:.4f}",
                    y=f"{fy:.4f}",
                    angle=f"{float(heading_rad_to_sumo_angle(h)):.3f}",
                    type="qcar",
                    speed=f"{float(rec[f'{prefix}_speed_mps']):.4f}",
                )
    _indent_write(fcd, out / f"{stem}.fcd.xml")

    cfg = ET.Element("configuration")
    inp = ET.SubElement(cfg, "input")
    ET.SubElement(inp, "net-file", value=f"{stem}.net.xml")
    ET.SubElement(inp, "route-files", value=f"{stem}.rou.xml")
    if poly_names:
        ET.SubElement(inp, "additional-files", value=",".join(poly_names))
    t = ET.SubElement(cfg, "time")
    ET.SubElement(t, "step-length", value=str(recording.files.meta.sumo_step_s))
    proc = ET.SubElement(cfg, "processing")
    ET.SubElement(proc, "collision.check-junctions", value="true")
    ET.SubElement(proc, "collision.mingap-factor", value="0")
    ET.SubElement(proc, "collision.action", value="warn")
    cfg_file = out / f"{stem}.sumocfg"
    _indent_write(cfg, cfg_file)
    return cfg_file
