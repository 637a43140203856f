"""``replay.json`` as a typed, bounded schema, and the check of a received export folder before SUMO runs.

:class:`ReplaySpec` is what ``sightline export-sumo`` writes (it builds the file through the schema) and
what ``sightline replay`` accepts: ids are SUMO ids (:data:`SUMO_ID`), files plain names in the folder,
numbers finite and within SUMO's ranges, at most :data:`MAX_VEHICLES` vehicles with distinct ids, and
at most one speed command per step of the longest run a config allows (:data:`MAX_RUN_S`).
:func:`load_replay_spec` then reads the files it names with the replay's guarded XML parser
(:func:`cosim.traci_replay.parse_xml`: no DOCTYPE, so no entity, no ``<include>``) and checks them
against it: the routes and the vehicle type exist, every route's edges are in the network, a
vehicle's lane and departure fit its first edge, the routes and additional files hold only the
elements an export writes (a ``<param>`` on a type could switch on a device that writes files), a
parked or waiting vehicle of the routes file is one the export writes (:func:`_check_static`: on the
network from time 0 with one stop, in a parking area of the additional files or on its lane, never one
of the driven ids), and the recorded FCD has finite numbers for known vehicles. All of that happens
before ``sumo`` starts, and every problem is one :class:`~cosim.errors.DataError` line naming the
file and the field.
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, ConfigDict, Field, StringConstraints, ValidationError, model_validator

from sightline.core.config import FrozenModel, format_validation_error
from sightline.cosim import traci_replay
from sightline.cosim.errors import DataError

SUMO_ID = r"^[A-Za-z0-9_][A-Za-z0-9_.:#-]{0,99}$"
"""A vehicle, route or type id: letters, digits and ``_ . : # -``, at most 100 characters."""
MAX_RUN_S = 600.0
"""The longest run a simulate config allows (``sim.max_duration_s`` is at most 600 s)."""
MIN_STEP_S = 0.001
"""SUMO's shortest step (it counts time in whole milliseconds)."""
MAX_COMMANDS = round(MAX_RUN_S / MIN_STEP_S)
"""The most speed commands a vehicle can have: one per step of the longest run at the shortest step."""
MAX_VEHICLES = 8
"""The most vehicles a replay inserts (a run has two)."""
MAX_ADDITIONAL_FILES = 8
"""The most additional (polygon) files a replay loads."""
MAX_REPLAY_BYTES = 128 * 2**20
"""The largest ``replay.json`` read (two vehicles at :data:`MAX_COMMANDS` take about 25 MB)."""
SPEED_MODE_MAX = 127
"""SUMO's speed mode is a bit set of 7 bits (0..127)."""
LANE_CHANGE_MODE_MAX = 4095
"""SUMO's lane-change mode is a bit set of 12 bits (0..4095)."""
ROUTE_ELEMENTS = frozenset({"vType", "route", "vehicle"})
"""What an exported routes file holds: types and routes (the replay inserts the driven vehicles itself)
and the run's parked and waiting vehicles."""
ADDITIONAL_ELEMENTS = frozenset({"poly", "poi", "parkingArea"})
"""What an exported additional file holds (building polygons, the parked cars' parking areas; no
detectors or other outputs)."""
ONE_CHILD = {"vehicle": "stop", "parkingArea": "space"}
"""The elements that hold exactly one child, of this kind (a parked or waiting vehicle its stop, a
parking area its one space); every other element holds none."""
ATTRIBUTES = {
    "vehicle": frozenset({"id", "type", "route", "depart", "departLane", "departPos", "departSpeed"}),
    "stop": frozenset({"parkingArea", "lane", "endPos", "duration", "parking"}),
    "parkingArea": frozenset({"id", "lane", "startPos", "endPos", "roadsideCapacity"}),
    "space": frozenset({"x", "y", "angle", "width", "length"}),
}
"""The attributes an export writes on the static vehicles' elements (no others are accepted)."""
MAX_STATIC_VEHICLES = 10_000
"""The most parked and waiting vehicles a routes file holds (a run's kerbs near its junction hold far
fewer)."""


def _sumo_id(value: str) -> str:
    if not re.match(SUMO_ID, value):
        raise ValueError("expected a SUMO id (letters, digits, '_', '.', ':', '#', '-'; at most 100)")
    return value


def _file_name(value: str) -> str:
    if not traci_replay.FILE_NAME.match(value):
        raise ValueError(
            "expected the name of a file in the folder (letters, digits, '_', '.', '-'), not a path"
        )
    return value


SumoId = Annotated[str, AfterValidator(_sumo_id)]
FileName = Annotated[str, AfterValidator(_file_name)]


class ReplayVehicle(FrozenModel):
    """One vehicle the replay inserts and drives."""

    model_config = ConfigDict(strict=True)

    id: SumoId
    """Its SUMO id (distinct within the file)."""
    route_id: SumoId
    """A route of the folder's routes file."""
    depart_lane: int = Field(ge=0, le=255)
    """Lane index on the route's first edge (below that edge's lane count)."""
    depart_pos_m: float = Field(ge=0)
    """Departure position along that lane (at most its length)."""
    speeds_mps: tuple[Annotated[float, Field(ge=0)], ...] = Field(max_length=MAX_COMMANDS)
    """The commanded speed for each step after the insertion step."""


class ReplaySpec(FrozenModel):
    """``replay.json``: the files, time base, vehicle type, modes and per-vehicle commands of one run."""

    model_config = ConfigDict(strict=True)

    format: Literal["sightline-replay"]
    version: Literal[2]
    run_id: int = Field(ge=0, le=2**63 - 1)
    kind: Annotated[str, StringConstraints(pattern=r"^[a-z_]{0,32}$")] = ""
    """The run's label (``collision``, ``near_miss``, ``safe``), for people; the replay ignores it."""
    collision_time_s: float | None = Field(default=None, ge=0)
    """When the run's collision happened (None: none), for people."""
    net_file: FileName
    route_file: FileName
    additional_files: tuple[FileName, ...] = Field(default=(), max_length=MAX_ADDITIONAL_FILES)
    fcd_file: FileName | None = None
    """The recorded frames as SUMO FCD, compared with the replay (None: no comparison)."""
    step_length_s: float = Field(ge=MIN_STEP_S, le=MAX_RUN_S)
    """SUMO's step: whole milliseconds."""
    type_id: SumoId
    speed_mode: int = Field(ge=0, le=SPEED_MODE_MAX)
    lane_change_mode: int = Field(ge=0, le=LANE_CHANGE_MODE_MAX)
    ego_id: SumoId
    """The vehicle the GUI follows by default (one of ``vehicles``)."""
    gui_zoom: float = Field(default=traci_replay.GUI_ZOOM, gt=0, le=1e6)
    vehicles: tuple[ReplayVehicle, ...] = Field(min_length=1, max_length=MAX_VEHICLES)

    @model_validator(mode="after")
    def _consistent(self) -> ReplaySpec:
        ms = self.step_length_s * 1000.0
        if abs(ms - round(ms)) > 1e-6:
            raise ValueError(f"step_length_s {self.step_length_s!r}: SUMO steps are whole milliseconds")
        ids = [v.id for v in self.vehicles]
        if len(set(ids)) != len(ids):
            raise ValueError(f"vehicles: duplicate id {next(i for i in ids if ids.count(i) > 1)!r}")
        if self.ego_id not in ids:
            raise ValueError(f"ego_id {self.ego_id!r}: not one of the vehicles {ids}")
        lengths = {len(v.speeds_mps) for v in self.vehicles}
        most = round(MAX_RUN_S / self.step_length_s) + 1
        if max(lengths) > most:
            raise ValueError(
                f"vehicles: more speed commands than the {most} steps of {MAX_RUN_S:g} s (the longest run) "
                f"at {self.step_length_s!r} s"
            )
        if len(lengths) != 1:
            raise ValueError("vehicles: the speed lists differ in length")
        return self

    def as_replay_dict(self) -> dict[str, Any]:
        """The content as :mod:`cosim.traci_replay` reads it (JSON types)."""
        return self.model_dump(mode="json")


class _NotJsonError(Exception):
    """``replay.json``'s text does not parse as JSON."""


def _parsed(text: bytes) -> Any:
    try:
        return json.loads(text)
    except (ValueError, RecursionError):
        raise _NotJsonError from None


def _as_tuples(value: Any) -> Any:
    """``value`` with every JSON array a tuple: the schema is strict, and a strict tuple takes no list
    in Python mode (validating from the JSON text would, but the config base's field validators make
    pydantic validate its fields from Python objects)."""
    if isinstance(value, list):
        return tuple(_as_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _as_tuples(v) for k, v in value.items()}
    return value


def load_replay_spec(folder: Path) -> ReplaySpec:
    """Folder ``folder``'s ``replay.json``, validated, with the files it names checked against it (see
    the module docstring); every problem a one-line :class:`DataError`. Runs no SUMO."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: not a folder (a folder written by `sightline export-sumo`)")
    source = folder / traci_replay.REPLAY_FILE
    if not source.is_file() and not source.is_symlink():
        raise DataError(f"{source}: not found (a folder written by `sightline export-sumo`)")
    try:
        path = traci_replay.folder_file(folder, traci_replay.REPLAY_FILE, "replay.json")
        size = path.stat().st_size
        if size > MAX_REPLAY_BYTES:
            raise DataError(f"{source}: {size} bytes, more than the {MAX_REPLAY_BYTES} a replay file has")
        text = path.read_bytes()
    except traci_replay.ReplayError as exc:
        raise DataError(str(exc)) from None
    except OSError as exc:
        raise DataError(f"{source}: unreadable ({exc.strerror or exc})") from None
    try:
        spec = ReplaySpec.model_validate(_as_tuples(_parsed(text)))
    except _NotJsonError:
        spec = None
    except ValidationError as exc:
        raise DataError(format_validation_error(exc, str(source), ReplaySpec)) from None
    if spec is None:
        try:
            spec = ReplaySpec.model_validate_json(text)  # not JSON: pydantic's own message says why
        except ValidationError as exc:
            raise DataError(format_validation_error(exc, str(source), ReplaySpec)) from None
    try:
        _check_files(folder, spec)
    except traci_replay.ReplayError as exc:
        raise DataError(str(exc)) from None
    return spec


def _check_files(folder: Path, spec: ReplaySpec) -> None:
    """The files ``spec`` names exist in ``folder`` (real paths inside it) and agree with it."""

    def file(name: str, field: str) -> Path:
        return traci_replay.folder_file(folder, name, field)

    lanes = _network_lanes(file(spec.net_file, "net_file"))
    route_path = file(spec.route_file, "route_file")
    areas: dict[str, str] = {}
    for name in spec.additional_files:
        path = file(name, "additional_files")
        _parking_areas(_only_elements(path, "additional", ADDITIONAL_ELEMENTS), path, lanes, areas)
    root = _only_elements(route_path, "routes", ROUTE_ELEMENTS)
    types = {str(t.get("id")) for t in root.iter("vType")}
    routes = {str(r.get("id")): str(r.get("edges", "")).split() for r in root.iter("route")}
    if spec.type_id not in types:
        raise DataError(f"{route_path}: no vType {spec.type_id!r} (replay.json's type_id)")
    for v in spec.vehicles:
        edges = routes.get(v.route_id)
        if edges is None:
            raise DataError(f"{route_path}: no route {v.route_id!r} (replay.json's vehicle {v.id})")
        unknown = [e for e in edges if e not in lanes]
        if not edges or unknown:
            raise DataError(
                f"{route_path}: route {v.route_id!r}: edge {unknown[0] if unknown else '(none)'!r} is not in "
                f"{spec.net_file}"
            )
        first = lanes[edges[0]]
        if v.depart_lane >= len(first):
            raise DataError(
                f"{folder / traci_replay.REPLAY_FILE}: vehicle {v.id}: depart_lane {v.depart_lane}, but edge "
                f"{edges[0]!r} has {len(first)} lane(s)"
            )
        if v.depart_pos_m > first[v.depart_lane]:
            raise DataError(
                f"{folder / traci_replay.REPLAY_FILE}: vehicle {v.id}: depart_pos_m {v.depart_pos_m!r} is "
                f"beyond lane {edges[0]}_{v.depart_lane} ({first[v.depart_lane]:g} m)"
            )
    _check_static(root, route_path, spec, lanes, types, routes, areas)
    if spec.fcd_file is not None:
        path = file(spec.fcd_file, "fcd_file")
        ids = {v.id for v in spec.vehicles}
        stray = sorted({vid for _, vid in traci_replay.read_fcd(path)} - ids)
        if stray:
            raise DataError(f"{path}: vehicle {stray[0]!r} is not one of replay.json's vehicles")


def _name(el: ET.Element, owner: str = "") -> str:
    """How an error names element ``el``: by its id, or as the child of ``owner``."""
    return f"<{el.tag}> of {owner}" if owner else f"<{el.tag} id={el.get('id')!r}>"


def _number(el: ET.Element, key: str, path: Path, owner: str = "") -> float:
    try:
        value = float(el.get(key, ""))
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise DataError(f"{path}: {_name(el, owner)}: '{key}' must be a finite number")
    return value


def _network_lanes(path: Path) -> dict[str, list[float]]:
    """Each normal edge of the network ``path`` -> its lanes' lengths (m), by lane index."""
    lanes: dict[str, list[float]] = {}
    for edge in traci_replay.parse_xml(path, "net").iter("edge"):
        if edge.get("function", "normal") == "internal" or edge.get("id") is None:
            continue
        lengths = [_number(lane, "length", path) for lane in edge.iter("lane")]
        lanes[str(edge.get("id"))] = lengths
    return lanes


def _only_elements(path: Path, root_tag: str, allowed: frozenset[str]) -> ET.Element:
    """The file's root, refused unless its children are ``allowed`` elements without children, except
    that each element of :data:`ONE_CHILD` holds exactly its one child (itself without children)."""
    root = traci_replay.parse_xml(path, root_tag)
    for child in root:
        one = ONE_CHILD.get(child.tag)
        if child.tag not in allowed:
            raise DataError(
                f"{path}: <{child.tag}> is refused (an export writes {', '.join(sorted(allowed))})"
            )
        if one is None and len(child):
            raise DataError(f"{path}: <{child.tag}> with <{child[0].tag}> inside is refused")
        if one is not None and (len(child) != 1 or child[0].tag != one or len(child[0])):
            inner = ", ".join(f"<{c.tag}>" for c in child.iter() if c is not child) or "nothing"
            raise DataError(
                f"{path}: <{child.tag}> is refused with {inner} inside (id {child.get('id')!r}; an "
                f"export writes one <{one}> without children)"
            )
    return root


def _attributes(el: ET.Element, path: Path, required: tuple[str, ...], owner: str = "") -> None:
    """``el`` (a child of ``owner``, if given) holds only the attributes :data:`ATTRIBUTES` allows it,
    and each of ``required``."""
    extra = sorted(set(el.attrib) - ATTRIBUTES[el.tag])
    missing = [key for key in required if key not in el.attrib]
    if extra or missing:
        what = f"attribute '{extra[0]}' is refused" if extra else f"lacks '{missing[0]}'"
        raise DataError(f"{path}: {_name(el, owner)}: {what}")


def _lane_length(lanes: dict[str, list[float]], lane_id: str) -> float | None:
    """The length of lane ``<edge>_<index>`` of the network, None if it has no such lane."""
    edge, _, index = lane_id.rpartition("_")
    if not index.isdigit() or edge not in lanes or int(index) >= len(lanes[edge]):
        return None
    return lanes[edge][int(index)]


def _within(el: ET.Element, key: str, path: Path, low: float, high: float, owner: str = "") -> float:
    value = _number(el, key, path, owner)
    if not low <= value <= high:
        raise DataError(f"{path}: {_name(el, owner)}: '{key}' {value!r}: expected [{low:g}, {high:g}]")
    return value


def _parking_areas(
    root: ET.Element, path: Path, lanes: dict[str, list[float]], areas: dict[str, str]
) -> None:
    """Adds the parking areas of additional file ``path`` (its ``root``) to ``areas`` (id -> lane): each
    as the export writes it, on a lane of the network, within the lane, without roadside spaces and with
    one space of finite position and angle and a positive size."""
    for area in root.iter("parkingArea"):
        _attributes(area, path, ("id", "lane", "startPos", "endPos", "roadsideCapacity"))
        area_id = _sumo_id_of(area, path)
        if area_id in areas:
            raise DataError(f"{path}: <parkingArea id={area_id!r}>: a second parking area of that id")
        lane_id = str(area.get("lane"))
        length = _lane_length(lanes, lane_id)
        if length is None:
            raise DataError(f"{path}: <parkingArea id={area_id!r}>: lane {lane_id!r} is not in the network")
        start = _within(area, "startPos", path, 0.0, length)
        _within(area, "endPos", path, start, length)
        if area.get("roadsideCapacity") != "0":
            raise DataError(f"{path}: <parkingArea id={area_id!r}>: 'roadsideCapacity' must be 0")
        space = area[0]
        _attributes(space, path, tuple(sorted(ATTRIBUTES["space"])), f"parkingArea {area_id!r}")
        owner = f"parkingArea {area_id!r}"
        for key in ("x", "y", "angle"):
            _number(space, key, path, owner)
        for key in ("width", "length"):
            if _number(space, key, path, owner) <= 0:
                raise DataError(f"{path}: <space> of {owner}: '{key}' must be > 0")
        areas[area_id] = lane_id


def _sumo_id_of(el: ET.Element, path: Path) -> str:
    value = str(el.get("id"))
    if not re.match(SUMO_ID, value):
        raise DataError(f"{path}: <{el.tag} id={value!r}>: expected a SUMO id")
    return value


def _check_static(
    root: ET.Element,
    path: Path,
    spec: ReplaySpec,
    lanes: dict[str, list[float]],
    types: set[str],
    routes: dict[str, list[str]],
    areas: dict[str, str],
) -> None:
    """The routes file's vehicles (``root``, file ``path``) are parked and waiting vehicles as the export
    writes them: at most :data:`MAX_STATIC_VEHICLES`, distinct ids none of which the replay drives, a
    known type and a route on the network, inserted at time 0 at speed 0 on a lane of the route's first
    edge, with one stop: in a parking area of the additional files on that edge (``departPos`` "stop",
    ``parking`` "true"), or on that lane within its length (``departPos`` its ``endPos``)."""
    driven = {v.id for v in spec.vehicles}
    seen: set[str] = set()
    for car in root.iter("vehicle"):
        _attributes(car, path, ("id", "type", "route", "depart", "departLane", "departPos", "departSpeed"))
        vid = _sumo_id_of(car, path)
        where = f"{path}: <vehicle id={vid!r}>"
        if vid in driven or vid in seen:
            raise DataError(
                f"{where}: {'a driven vehicle' if vid in driven else 'a second vehicle'} of that id"
            )
        seen.add(vid)
        if len(seen) > MAX_STATIC_VEHICLES:
            raise DataError(f"{path}: more than {MAX_STATIC_VEHICLES} parked and waiting vehicles")
        if car.get("type") not in types:
            raise DataError(f"{where}: no vType {car.get('type')!r}")
        edges = routes.get(str(car.get("route")))
        if not edges or any(e not in lanes for e in edges):
            raise DataError(f"{where}: route {car.get('route')!r} is not a route on {spec.net_file}")
        if car.get("depart") != "0" or car.get("departSpeed") != "0":
            raise DataError(f"{where}: 'depart' and 'departSpeed' must be 0 (it stands from the start)")
        lane_index = str(car.get("departLane"))
        if not lane_index.isdigit() or int(lane_index) >= len(lanes[edges[0]]):
            raise DataError(f"{where}: departLane {lane_index!r} is not a lane of {edges[0]!r}")
        stop = car[0]
        _attributes(stop, path, ("duration",), f"vehicle {vid!r}")
        if _number(stop, "duration", path, f"vehicle {vid!r}") <= 0:
            raise DataError(f"{where}: the <stop>'s 'duration' must be > 0")
        if "parkingArea" in stop.attrib:
            area = str(stop.get("parkingArea"))
            if area not in areas:
                raise DataError(f"{where}: parkingArea {area!r} is not in the additional files")
            if "lane" in stop.attrib or "endPos" in stop.attrib:
                raise DataError(f"{where}: a <stop> in a parkingArea names no lane or endPos")
            if areas[area] != f"{edges[0]}_{lane_index}":
                raise DataError(
                    f"{where}: parkingArea {area!r} is on lane {areas[area]!r}, not its departure lane"
                )
            if stop.get("parking") != "true" or car.get("departPos") != "stop":
                raise DataError(f"{where}: parked in {area!r} needs parking 'true' and departPos 'stop'")
            continue
        lane_id = str(stop.get("lane"))
        if lane_id != f"{edges[0]}_{lane_index}" or "parking" in stop.attrib:
            raise DataError(
                f"{where}: a waiting vehicle stops on its departure lane, not {lane_id!r} (no parking)"
            )
        end = _within(stop, "endPos", path, 0.0, lanes[edges[0]][int(lane_index)], f"vehicle {vid!r}")
        if _number(car, "departPos", path) != end:
            raise DataError(
                f"{where}: departPos must be the stop's endPos {end!r} (it waits where it stands)"
            )
