"""Export one simulated run as a SUMO scenario that SUMO's own binaries replay exactly.

The folder holds the network, the buildings the run had (shipped or generated), a ``.sumocfg`` with the
options every run uses (:data:`cosim.session.SUMO_RUN_OPTIONS`), a ``.rou.xml`` with the run's vehicle
type (:func:`cosim.session.vehicle_type_attributes`) and routes, a gui-settings file, the recorded sensor
frames as SUMO FCD (front bumper, angle in degrees clockwise from north) and ``replay.json``: the
per-step speed commands, re-planned from the folder's config and the run's seed (the plan is checked
against ``runs.parquet``). :mod:`cosim.traci_replay` (copied in as ``replay.py``) drives ``sumo`` or
``sumo-gui`` with them through TraCI.

A run with ``scenario.parked`` on also gets its parked and waiting vehicles (:mod:`cosim.parked`,
re-planned with the run by :func:`cosim.runner.plan_scene` and counted against the run row), as
vehicles of the ``.rou.xml`` that stand from time 0 to the end. SUMO's plain parking stop would put a
parked car a fixed 3.2 m beside its lane (right for a full-size street, wrong at QCar scale), so each
parked car gets its own ``<parkingArea>`` in ``<stem>.parking.add.xml`` with one ``<space>`` at its
exact place: SUMO puts a car's front bumper at the space's ``x``, ``y`` and gives it the angle
``180 - angle`` (degrees, clockwise from north). A waiting car stops on its lane at its front bumper's
lane position.
"""

from __future__ import annotations

import itertools
import math
import numbers
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from sightline.core.config import format_validation_error
from sightline.core.outputs import OutputError, check_output_dir
from sightline.core.tables import GT_BASE_COLUMNS, RUN_KINDS, RUNS_FILE, VEHICLE_IDS
from sightline.core.writing import atomic_write_bytes, atomic_write_text
from sightline.cosim import traci_replay
from sightline.cosim.config import VehicleConfig
from sightline.cosim.errors import DataError
from sightline.cosim.parked import StaticVehicle
from sightline.cosim.replay import Recording, open_recording
from sightline.cosim.replay_spec import ReplaySpec, ReplayVehicle
from sightline.cosim.runner import Scene, SimContext, plan_scene, run_generators, sumo_step_s
from sightline.cosim.scenario import RunPlan
from sightline.cosim.session import (
    LANE_CHANGE_MODE_OFF,
    SPEED_MODE_ALL_CHECKS_OFF,
    STATIC_STOP_S,
    SUMO_RUN_OPTIONS,
    VEHICLE_TYPE_ID,
    heading_rad_to_sumo_angle,
    static_type_id,
    vehicle_type_attributes,
)
from sightline.sensors.geometry import Footprints


def _indent_write(root: ET.Element, path: Path) -> None:
    ET.indent(root)
    atomic_write_bytes(path, ET.tostring(root, encoding="UTF-8", xml_declaration=True))


def export_run(data: Path, run_id: int, out: Path, force: bool = False) -> Path:
    """Write the SUMO scenario of run ``run_id`` of folder ``data`` into ``out``; returns the .sumocfg.

    ``out`` must be new or empty unless ``force`` (then none of the names written may be a folder
    there; a link is replaced, never written through). Raises :class:`DataError` if the run is
    missing, failed, has a row that cannot be its own (:func:`_checked_row`), or its plan (and its
    parked and waiting vehicles, where the row counts them) cannot be reproduced from the folder's
    config and seed; all of that is checked before the first file is written.
    """
    plan_cols = [f"{vid}_{name}" for vid in VEHICLE_IDS for name in ("route", "depart_pos_m")]
    recording = open_recording(data, ("run_id", "status", "duration_s", *plan_cols), GT_BASE_COLUMNS)
    run = _completed_run(recording, run_id, data)
    config = recording.config
    dt = sumo_step_s(config)
    seed, duration_s = _checked_row(run, recording, dt, data)
    stem = f"run{run_id}"
    check_output_dir(out, force)
    _check_names_free(out, stem)
    ctx = SimContext.create(recording.source, config, seed, sensing=False)
    try:
        scene = plan_scene(ctx, run_generators(seed, run_id))
    except ValueError as exc:
        raise DataError(
            f"{data / RUNS_FILE}: run {run_id}: the folder's config and seed do not re-plan it ({exc})"
        ) from None
    plan = scene.plan
    _check_plan(plan, run, data)
    _check_static(scene, run, data)
    n_commands = round(duration_s / dt)
    frames = recording.files.frames
    frames = frames[frames["run_id"] == run_id]
    additional = [f"{stem}.buildings.poly.xml"] if len(ctx.network.footprints) else []
    parked = [v for v in scene.static if v.parking]
    if parked:
        additional.append(f"{stem}.parking.add.xml")
    try:
        replay = _replay_spec(run, run_id, stem, dt, plan, n_commands, additional)
    except ValidationError as exc:
        raise DataError(
            format_validation_error(exc, f"{data / RUNS_FILE}: run {run_id}: replay.json")
        ) from None

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / replay.net_file, ctx.network.net_file.read_bytes())
    if len(ctx.network.footprints):
        _write_buildings(ctx.network.footprints, out / f"{stem}.buildings.poly.xml")
    if parked:
        _write_parking(parked, out / f"{stem}.parking.add.xml")
    vehicle = config.scenario.vehicle
    _write_routes(plan, scene.static, vehicle, out / replay.route_file)
    _write_fcd(frames, float(vehicle.length_m), out / f"{stem}.fcd.xml")
    _write_view(out / f"{stem}.view.xml", dt)
    _write_sumocfg(out / f"{stem}.sumocfg", stem, additional, dt, (n_commands + 1) * dt)
    atomic_write_text(out / traci_replay.REPLAY_FILE, replay.model_dump_json(indent=1) + "\n")
    atomic_write_bytes(out / "replay.py", Path(traci_replay.__file__).read_bytes())
    return out / f"{stem}.sumocfg"


def _export_names(stem: str) -> tuple[str, ...]:
    """Every file :func:`export_run` may write for run ``stem``."""
    ends = ("net.xml", "buildings.poly.xml", "parking.add.xml", "rou.xml", "fcd.xml", "view.xml", "sumocfg")
    return (*(f"{stem}.{end}" for end in ends), traci_replay.REPLAY_FILE, "replay.py")


def _check_names_free(out: Path, stem: str) -> None:
    """With ``--force`` an existing ``out`` may hold the export's names, but not as folders (a file
    cannot replace one)."""
    for name in _export_names(stem):
        path = out / name
        if path.is_dir() and not path.is_symlink():
            raise OutputError(f"--out {out}: {name} is a folder there, expected a file or nothing")


def _checked_row(run: Any, recording: Recording, dt_s: float, data: Path) -> tuple[int, float]:
    """The seed and duration of run row ``run``, checked with the other values the export reads (the
    kind, the collision time, the planned departures): each a one-line :class:`DataError` naming the
    table, the run and the column."""
    where = f"{data / RUNS_FILE}: run {int(run['run_id'])}"
    raw_seed = run["seed"] if "seed" in run.index else recording.files.meta.seed
    seed = _whole(raw_seed)
    if seed is None or not 0 <= seed < 2**63:
        raise DataError(f"{where}: seed {_shown(raw_seed)}: expected a whole number in [0, 2**63)")
    duration_s = _finite_or_none(run["duration_s"])
    longest = float(recording.config.sim.max_duration_s) + dt_s
    if duration_s is None or not 0 < duration_s <= longest:
        raise DataError(
            f"{where}: duration_s {_shown(run['duration_s'])}: expected a finite time in (0, {longest:g}] s "
            "(the config's sim.max_duration_s and one step)"
        )
    if "kind" in run.index and str(run["kind"]) not in RUN_KINDS:
        raise DataError(f"{where}: kind {_shown(run['kind'])}: expected one of {', '.join(RUN_KINDS)}")
    hit = run.get("collision_time_s")
    hit_s = _finite_or_none(hit)
    if hit is not None and not _is_missing(hit) and (hit_s is None or hit_s < 0):
        raise DataError(f"{where}: collision_time_s {_shown(hit)}: expected a time >= 0 s or none")
    for vid in VEHICLE_IDS:
        pos = run[f"{vid}_depart_pos_m"]
        if _finite_or_none(pos) is None:
            raise DataError(f"{where}: {vid}_depart_pos_m {_shown(pos)}: expected a finite position (m)")
    return seed, duration_s


def _shown(value: object) -> str:
    """``value`` as a person reads it in an error (a NumPy scalar as the Python number it holds)."""
    return repr(value.item() if isinstance(value, np.generic) else value)


def _whole(value: object) -> int | None:
    """``value`` as an int if it is a whole number (an integer, or a float with no fraction)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real) and math.isfinite(float(value)) and float(value).is_integer():
        return int(float(value))
    return None


def _is_missing(value: object) -> bool:
    return isinstance(value, numbers.Real) and math.isnan(float(value))


def _completed_run(recording: Recording, run_id: int, data: Path) -> Any:
    """Run ``run_id``'s row of the recording's ``runs.parquet`` (a pandas Series); a missing or failed
    run is a :class:`DataError` naming the table."""
    runs = recording.files.runs
    row = runs[runs["run_id"] == run_id]
    if row.empty:
        raise DataError(f"{data / RUNS_FILE}: no run with run_id {run_id}")
    run = row.iloc[0]
    if str(run["status"]) != "ok":
        raise DataError(f"{data / RUNS_FILE}: run {run_id} did not complete ({run['status']})")
    return run


def _write_routes(
    plan: RunPlan, static: tuple[StaticVehicle, ...], vehicle: VehicleConfig, path: Path
) -> None:
    """The ``.rou.xml``: the vehicle type every run uses (``cosim.session.vehicle_type_attributes`` of
    ``vehicle``'s size) and one route per planned vehicle, ``route_<id>`` (the replay inserts and drives
    those vehicles); then the static vehicles as ``SumoSession.place_static`` adds them: a type per
    class and size, a one-edge route each, and the vehicle itself at time 0 with one stop that outlasts
    the run, in its parking area (:func:`_write_parking`) or on its lane at its front bumper."""
    routes = ET.Element("routes")
    attrs = vehicle_type_attributes(vehicle.length_m, vehicle.width_m, vehicle.height_m)
    ET.SubElement(routes, "vType", {"id": VEHICLE_TYPE_ID, **{k: repr(v) for k, v in attrs.items()}})
    for v in plan.vehicles:
        ET.SubElement(routes, "route", id=f"route_{v.id}", edges=" ".join(v.path.edges))
    types: set[str] = set()
    for s in static:
        type_id = static_type_id(s)
        if type_id not in types:
            types.add(type_id)
            size = vehicle_type_attributes(s.length_m, s.width_m, s.height_m)
            ET.SubElement(routes, "vType", {"id": type_id, **{k: repr(x) for k, x in size.items()}})
    for s in static:
        ET.SubElement(routes, "route", id=f"route_{s.id}", edges=s.lane_id.rsplit("_", 1)[0])
    for s in static:
        lane_index = s.lane_id.rsplit("_", 1)[1]
        car = ET.SubElement(
            routes,
            "vehicle",
            id=s.id,
            type=static_type_id(s),
            route=f"route_{s.id}",
            depart="0",
            departLane=lane_index,
            departPos="stop" if s.parking else repr(float(s.pos_m)),
            departSpeed="0",
        )
        if s.parking:
            ET.SubElement(
                car, "stop", parkingArea=_parking_id(s), duration=repr(STATIC_STOP_S), parking="true"
            )
        else:
            ET.SubElement(
                car, "stop", lane=s.lane_id, endPos=repr(float(s.pos_m)), duration=repr(STATIC_STOP_S)
            )
    _indent_write(routes, path)


def _parking_id(vehicle: StaticVehicle) -> str:
    return f"parking_{vehicle.id}"


def _write_parking(parked: list[StaticVehicle], path: Path) -> None:
    """The parked cars' ``<parkingArea>`` s, one per car: on its lane from its rear to its front bumper's
    lane position (where SUMO inserts it), no roadside spaces, and one ``<space>`` at its front bumper
    (body centre plus half its length along the heading) with the angle that gives the car its heading
    (SUMO parks a car at ``180 - angle``)."""
    root = ET.Element("additional")
    for v in parked:
        half = 0.5 * v.length_m
        front_x = v.x_m + half * math.cos(v.heading_rad)
        front_y = v.y_m + half * math.sin(v.heading_rad)
        angle = (180.0 - float(heading_rad_to_sumo_angle(v.heading_rad))) % 360.0
        area = ET.SubElement(
            root,
            "parkingArea",
            id=_parking_id(v),
            lane=v.lane_id,
            startPos=repr(max(float(v.pos_m - v.length_m), 0.0)),
            endPos=repr(float(v.pos_m)),
            roadsideCapacity="0",
        )
        ET.SubElement(
            area,
            "space",
            x=repr(front_x),
            y=repr(front_y),
            angle=repr(angle),
            width=repr(float(v.width_m)),
            length=repr(float(v.length_m)),
        )
    _indent_write(root, path)


def _replay_spec(
    run: Any, run_id: int, stem: str, dt_s: float, plan: RunPlan, n_commands: int, additional: list[str]
) -> ReplaySpec:
    """``replay.json``'s content (:class:`cosim.replay_spec.ReplaySpec`, what ``sightline replay``
    accepts): the files, the step length ``dt_s``, the type and modes ``SumoSession`` uses, and per
    vehicle its route, departure and the first ``n_commands`` per-step speed commands of the plan."""
    vehicles = tuple(
        ReplayVehicle(
            id=v.id,
            route_id=f"route_{v.id}",
            depart_lane=int(v.path.depart_lane),
            depart_pos_m=float(v.depart_pos_m),
            speeds_mps=tuple(float(x) for x in v.speeds_mps[:n_commands]),
        )
        for v in plan.vehicles
    )
    return ReplaySpec(
        format=traci_replay.REPLAY_FORMAT,
        version=traci_replay.REPLAY_VERSION,
        run_id=int(run_id),
        kind=str(run["kind"]) if "kind" in run.index else "",
        collision_time_s=_finite_or_none(run.get("collision_time_s")),
        net_file=f"{stem}.net.xml",
        route_file=f"{stem}.rou.xml",
        additional_files=tuple(additional),
        fcd_file=f"{stem}.fcd.xml",
        step_length_s=dt_s,
        type_id=VEHICLE_TYPE_ID,
        speed_mode=SPEED_MODE_ALL_CHECKS_OFF,
        lane_change_mode=LANE_CHANGE_MODE_OFF,
        ego_id=VEHICLE_IDS[0],
        gui_zoom=traci_replay.GUI_ZOOM,
        vehicles=vehicles,
    )


def _finite_or_none(value: object) -> float | None:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _check_plan(plan: RunPlan, run: Any, data: Path) -> None:
    """The re-planned run must be the recorded one (same routes and departure positions)."""
    for v in plan.vehicles:
        route, pos = str(run[f"{v.id}_route"]), float(run[f"{v.id}_depart_pos_m"])
        if v.path.id != route or abs(v.depart_pos_m - pos) > 1e-9:
            raise DataError(
                f"{data / RUNS_FILE}: run {int(run['run_id'])}: the folder's config and seed re-plan {v.id} "
                f"on {v.path.id} at {v.depart_pos_m:.4f} m, the table says {route} at {pos:.4f} m "
                "(simulated by another version?)"
            )


def _check_static(scene: Scene, run: Any, data: Path) -> None:
    """The re-planned parked and waiting vehicles must be as many as the run row counts
    (``parked_vehicles``, ``waiting_vehicles``, where the table has them; a missing value counts
    none)."""
    parked = sum(v.parking for v in scene.static)
    for column, planned in (("parked_vehicles", parked), ("waiting_vehicles", len(scene.static) - parked)):
        if column not in run.index:
            continue
        raw = run[column]
        table = 0 if _is_missing(raw) or raw is None else _whole(raw)
        if table is None or table < 0:
            raise DataError(
                f"{data / RUNS_FILE}: run {int(run['run_id'])}: {column} {_shown(raw)}: expected a whole "
                "number >= 0"
            )
        if table != planned:
            raise DataError(
                f"{data / RUNS_FILE}: run {int(run['run_id'])}: the folder's config and seed re-plan "
                f"{planned} {column.replace('_', ' ')}, the table's {column} says {table} "
                "(simulated by another version?)"
            )


def _write_buildings(footprints: Footprints, path: Path) -> None:
    root = ET.Element("additional")
    for pid, poly in zip(footprints.ids, footprints.polygons, strict=True):
        shape = " ".join(f"{x!r},{y!r}" for x, y in np.asarray(poly).tolist())
        ET.SubElement(
            root, "poly", id=pid, type="building", color="180,160,140", fill="1", layer="1", shape=shape
        )
    _indent_write(root, path)


def _write_fcd(frames: Any, length: float, path: Path) -> None:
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
                    x=f"{fx:.6f}",
                    y=f"{fy:.6f}",
                    angle=f"{float(heading_rad_to_sumo_angle(h)):.4f}",
                    type=VEHICLE_TYPE_ID,
                    speed=f"{float(rec[f'{prefix}_speed_mps']):.4f}",
                )
    _indent_write(fcd, path)


def _write_view(path: Path, dt_s: float) -> None:
    """sumo-gui settings: the real-world scheme (buildings filled), real-time delay."""
    root = ET.Element("viewsettings")
    ET.SubElement(root, "scheme", name="real world")
    ET.SubElement(root, "delay", value=f"{traci_replay.GUI_DELAY_FACTOR * dt_s * 1000.0:.0f}")
    _indent_write(root, path)


def _write_sumocfg(path: Path, stem: str, additional: list[str], dt_s: float, end_s: float) -> None:
    """The folder's ``.sumocfg`` for a person opening it: the files, the run's options and step, and
    the end of the run (``end_s``; the parked and waiting vehicles would stand for ever)."""
    cfg = ET.Element("configuration")
    cfg.append(
        ET.Comment(
            " The vehicles are inserted and driven by replay.py (python replay.py, add the gui flag) or "
            "sightline replay FOLDER; opened alone this shows the network, the buildings and the parked "
            "and waiting vehicles only. "
        )
    )
    inp = ET.SubElement(cfg, "input")
    ET.SubElement(inp, "net-file", value=f"{stem}.net.xml")
    ET.SubElement(inp, "route-files", value=f"{stem}.rou.xml")
    if additional:
        ET.SubElement(inp, "additional-files", value=",".join(additional))
    t = ET.SubElement(cfg, "time")
    ET.SubElement(t, "step-length", value=repr(dt_s))
    ET.SubElement(t, "end", value=f"{end_s:.3f}")
    proc = ET.SubElement(cfg, "processing")
    for key, value in SUMO_RUN_OPTIONS:
        ET.SubElement(proc, key, value=value)
    gui = ET.SubElement(cfg, "gui_only")
    ET.SubElement(gui, "gui-settings-file", value=f"{stem}.view.xml")
    _indent_write(cfg, path)
