"""Network folders from OpenStreetMap data (``sightline nets import-osm``).

SUMO's own tools do the reading: ``netconvert --osm-files`` builds the roads (passenger roads only,
traffic lights turned into priority junctions, so every junction has right of way and SUMO checks
collisions on it) and writes them as plain XML; ``polyconvert`` with SUMO's OSM type map
(``data/typemap/osmPolyconvert.typ.xml``) turns the buildings into polygons in the same projected,
offset coordinates (it reads the projection from the network netconvert just wrote, so the two
agree). Both are then scaled about the origin by ``scale`` (0.1: QCar size) and written as a usual
network folder: ``NAME.nod.xml``, ``NAME.edg.xml``, ``NAME.poly.xml`` and ``network.yaml`` (with the
source and its licence: OSM data is ODbL, (c) OpenStreetMap contributors). Each road gets one lane per
direction unless ``lanes`` says otherwise, the shipped networks' lane width and speed, and no
connection file (netconvert derives the connections). The folder is then built and checked like a
shipped one: it must give at least one pair of conflicting lane paths.
"""

from __future__ import annotations

import gzip
import math
import os
import re
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import yaml

from sightline.core.outputs import check_name, check_output_dir
from sightline.core.qcar import QCAR_WIDTH_M
from sightline.core.tables import EncounterKind
from sightline.core.writing import atomic_write_bytes, atomic_write_text
from sightline.cosim.errors import NetworkError
from sightline.cosim.networks import NETS_ROOT, build_network, load_network, resolve_network, sumo_binary
from sightline.cosim.paths import conflicting_pairs, enumerate_paths

LANE_SPEED_MPS = 10.0
"""Speed limit written on every lane, as on the shipped networks (runs command their speeds with every
SUMO check off, speed mode 32, so the limit never binds)."""
VEHICLE_WIDTH_M = QCAR_WIDTH_M
"""Vehicle width of the conflict test that keeps only networks with crossings (the QCar's)."""
MAX_LANE_PATHS = 400
"""More lane paths than this (a large extract) is refused: ask for a smaller ``--bbox``."""

NETCONVERT_OSM_OPTIONS: tuple[str, ...] = (
    "--remove-edges.isolated",
    "true",
    "--geometry.remove",
    "true",
    "--junctions.join",
    "true",
    "--roundabouts.guess",
    "true",
    "--no-turnarounds",
    "true",
    "--tls.discard-loaded",
    "true",
    "--tls.discard-simple",
    "true",
    "--osm.turn-lanes",
    "false",
    "--no-warnings",
    "true",
)


@dataclass(frozen=True)
class ImportResult:
    """What ``import_osm`` wrote: the folder, counts, and the conflicting path pairs found."""

    folder: Path
    nodes: int
    edges: int
    buildings: int
    lane_paths: int
    conflicting_pairs: int


def parse_bbox(text: str) -> tuple[float, float, float, float]:
    """``west,south,east,north`` in degrees (WGS84), as OSM and netconvert write bounding boxes."""
    parts = text.split(",")
    try:
        west, south, east, north = (float(p) for p in parts)
    except ValueError:
        raise NetworkError(f"--bbox {text!r}: expected west,south,east,north in degrees") from None
    finite = all(math.isfinite(v) for v in (west, south, east, north))
    if not finite or not (-180 <= west < east <= 180 and -90 <= south < north <= 90):
        raise NetworkError(
            f"--bbox {text!r}: expected west < east in [-180, 180] and south < north in [-90, 90]"
        )
    return west, south, east, north


def _check_osm(path: Path) -> None:
    """``path`` is OpenStreetMap XML (``.osm``, or gzipped ``.osm.gz``): an ``<osm>`` root."""
    if not path.is_file():
        raise NetworkError(f"{path}: no such OSM file")
    opener = gzip.open if path.suffix == ".gz" else open
    try:
        with opener(path, "rb") as stream:
            for _, elem in ET.iterparse(stream, events=("start",)):
                if elem.tag != "osm":
                    raise NetworkError(
                        f"{path}: expected OpenStreetMap XML (an <osm> root), got <{elem.tag}>"
                    )
                return
    except (ET.ParseError, OSError, EOFError) as exc:
        raise NetworkError(f"{path}: not OpenStreetMap XML ({exc}); .pbf must be converted first") from None
    raise NetworkError(f"{path}: empty file, expected OpenStreetMap XML")


def _run(cmd: list[str], what: str, path: Path) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        detail = " ".join((proc.stderr or proc.stdout).split())[:300]
        raise NetworkError(f"{path}: {what} failed: {detail}")


def _scaled_shape(shape: str, scale: float) -> str:
    points = []
    for pair in shape.split():
        x, y = (float(c) for c in pair.split(",")[:2])
        points.append(f"{x * scale:.4f},{y * scale:.4f}")
    return " ".join(points)


def _type_priorities(types_file: Path) -> dict[str, str]:
    if not types_file.exists():
        return {}
    root = ET.parse(types_file).getroot()
    return {t.get("id", ""): t.get("priority", "") for t in root.iter("type") if t.get("priority")}


def _write_nodes(plain_nodes: Path, out: Path, scale: float, name: str) -> int:
    root = ET.parse(plain_nodes).getroot()
    nodes = ET.Element("nodes")
    for node in root.iter("node"):
        kind = node.get("type", "priority")
        if kind in ("traffic_light", "traffic_light_right_on_red", "traffic_light_unregulated"):
            kind = "priority"
        attrs = {
            "id": node.get("id", ""),
            "x": f"{float(node.get('x', 'nan')) * scale:.4f}",
            "y": f"{float(node.get('y', 'nan')) * scale:.4f}",
            "type": kind,
        }
        ET.SubElement(nodes, "node", attrs)
    nodes.insert(
        0, ET.Comment(f" {name}: imported from OpenStreetMap, scaled by {scale} (see network.yaml) ")
    )
    _write(nodes, out)
    return len(nodes) - 1


def _write_edges(plain_edges: Path, types_file: Path, out: Path, scale: float, lanes: int | None) -> int:
    priorities = _type_priorities(types_file)
    root = ET.parse(plain_edges).getroot()
    edges = ET.Element("edges")
    for edge in root.iter("edge"):
        attrs = {"id": edge.get("id", ""), "from": edge.get("from", ""), "to": edge.get("to", "")}
        priority = edge.get("priority") or priorities.get(edge.get("type", ""), "")
        if priority:
            attrs["priority"] = priority
        attrs["numLanes"] = str(lanes) if lanes is not None else edge.get("numLanes", "1")
        attrs["speed"] = repr(LANE_SPEED_MPS)
        if edge.get("shape"):
            attrs["shape"] = _scaled_shape(edge.get("shape", ""), scale)
        if edge.get("spreadType"):
            attrs["spreadType"] = edge.get("spreadType", "")
        ET.SubElement(edges, "edge", attrs)
    _write(edges, out)
    return len(edges)


def _write_buildings(polys: Path, out: Path, scale: float) -> int:
    root = ET.parse(polys).getroot() if polys.exists() else ET.Element("additional")
    additional = ET.Element("additional")
    n = 0
    for poly in root.iter("poly"):
        if not str(poly.get("type", "")).startswith("building"):
            continue
        shape = _scaled_shape(poly.get("shape", ""), scale)
        if len(shape.split()) < 4:  # a closed ring of at least three corners
            continue
        attrs = {
            "id": poly.get("id", f"building{n}"),
            "type": "building",
            "color": "180,160,140",
            "fill": "1",
            "layer": "1",
            "shape": shape,
        }
        ET.SubElement(additional, "poly", attrs)
        n += 1
    _write(additional, out)
    return n


def _write(root: ET.Element, path: Path) -> None:
    ET.indent(root)
    atomic_write_bytes(path, ET.tostring(root, encoding="UTF-8", xml_declaration=True))


@dataclass(frozen=True)
class OsmImportOptions:
    """How ``import_osm`` reads and scales an extract (the ``nets import-osm`` options).

    ``bbox``: keep only roads inside west,south,east,north (degrees, WGS84), and the buildings within
    the roads' extent (None: the whole extract); ``scale``: factor on every coordinate, in (0, 1] (0.1:
    QCar size); ``lanes``: lanes per direction on every road, 1 to 4 (None: as OSM tags them);
    ``vclasses``: the SUMO vehicle classes whose roads are kept (SUMO's OSM type map; a race track is
    ``vip``; the written roads allow every class, so the QCars drive them all); ``force``: replace an
    existing network folder.
    """

    bbox: tuple[float, float, float, float] | None = None
    scale: float = 0.1
    lanes: int | None = 1
    vclasses: tuple[str, ...] = ("passenger",)
    force: bool = False

    def check(self) -> None:
        """Raise :class:`NetworkError` naming the first option out of range (checked before any file)."""
        if not (math.isfinite(self.scale) and 0 < self.scale <= 1):
            raise NetworkError(f"--scale {self.scale}: expected a factor in (0, 1] (0.1: QCar size)")
        if not self.vclasses or not all(re.fullmatch(r"[a-z_]+", v) for v in self.vclasses):
            raise NetworkError(
                f"--vclass {','.join(self.vclasses)}: expected SUMO vehicle class names (passenger, vip, ...)"
            )
        if self.lanes is not None and not 1 <= self.lanes <= 4:
            raise NetworkError(f"--lanes {self.lanes}: expected 1 to 4 lanes per direction")


def import_osm(
    osm_file: Path, name: str, root: Path = NETS_ROOT, options: OsmImportOptions = OsmImportOptions()
) -> ImportResult:
    """Build network folder ``root/name`` from OSM XML ``osm_file`` (see the module docstring).

    The stages: check the name, the options and the OSM file; netconvert the roads and polyconvert the
    buildings in a private folder beside ``root/name``; write the scaled network folder there, build it
    and check that it has a crossing or merging pair of lane paths; only then rename it into place, so
    a failure leaves no folder (and an existing one, replaced only with ``options.force``, untouched).
    Raises :class:`NetworkError` naming the file or option.
    """
    check_name(name, "--name")
    options.check()
    osm_file = Path(osm_file).resolve()
    _check_osm(osm_file)
    check_output_dir(Path(root) / name, options.force, "network folder", keep_files=True)
    root = Path(root).resolve()
    folder = root / name
    if os.path.lexists(folder) and not options.force:
        raise NetworkError(f"{folder}: exists (use --force to replace it)")
    root.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{name}-", dir=root) as tmp_name:
        tmp = Path(tmp_name)
        _netconvert_roads(osm_file, tmp, options)
        _polyconvert_buildings(osm_file, tmp)
        staged = tmp / name
        counts = _write_folder(tmp, staged, name, osm_file, options)
        n_paths, n_pairs = _check_conflicts(staged, osm_file, options.bbox)
        shutil.rmtree(staged / ".build", ignore_errors=True)
        if folder.exists():
            shutil.rmtree(folder)
        staged.replace(folder)
    return ImportResult(folder, *counts, n_paths, n_pairs)


def _netconvert_roads(osm_file: Path, tmp: Path, options: OsmImportOptions) -> None:
    """netconvert the extract's roads into ``tmp``: ``full.net.xml`` (polyconvert's projection) and the
    plain ``plain.{nod,edg,typ}.xml`` the folder is written from; no road kept is an error."""
    cmd = [sumo_binary("netconvert"), "--osm-files", str(osm_file), *NETCONVERT_OSM_OPTIONS]
    cmd += ["--keep-edges.by-vclass", ",".join(options.vclasses)]
    if options.bbox is not None:
        cmd += ["--keep-edges.in-geo-boundary", ",".join(repr(v) for v in options.bbox)]
    cmd += ["-o", str(tmp / "full.net.xml"), "--plain-output-prefix", str(tmp / "plain")]
    _run(cmd, "netconvert", osm_file)
    if not (tmp / "plain.edg.xml").exists() or not ET.parse(tmp / "plain.edg.xml").getroot().findall("edge"):
        raise NetworkError(f"{osm_file}: no passenger roads" + (" in --bbox" if options.bbox else ""))


def _polyconvert_buildings(osm_file: Path, tmp: Path) -> None:
    """polyconvert the extract's polygons into ``tmp/polys.xml``, in the coordinates of
    ``tmp/full.net.xml`` and pruned to its extent, typed by SUMO's OSM type map when installed."""
    typemap = Path(sumo_binary("polyconvert")).parents[1] / "data" / "typemap" / "osmPolyconvert.typ.xml"
    poly_cmd = [
        sumo_binary("polyconvert"),
        "--osm-files",
        str(osm_file),
        "--net-file",
        str(tmp / "full.net.xml"),
        "--prune.in-net",
        "true",
        "-o",
        str(tmp / "polys.xml"),
    ]
    if typemap.exists():
        poly_cmd += ["--type-file", str(typemap)]
    _run(poly_cmd, "polyconvert", osm_file)


def _write_folder(
    tmp: Path, staged: Path, name: str, osm_file: Path, options: OsmImportOptions
) -> tuple[int, int, int]:
    """Write network folder ``staged`` from netconvert's and polyconvert's outputs in ``tmp``, scaled
    by ``options.scale``: nodes, edges, buildings and ``network.yaml`` (source and licence). Returns
    the counts of nodes, edges and buildings written."""
    scale, bbox = options.scale, options.bbox
    staged.mkdir()
    n_nodes = _write_nodes(tmp / "plain.nod.xml", staged / f"{name}.nod.xml", scale, name)
    n_edges = _write_edges(
        tmp / "plain.edg.xml", tmp / "plain.typ.xml", staged / f"{name}.edg.xml", scale, options.lanes
    )
    n_buildings = _write_buildings(tmp / "polys.xml", staged / f"{name}.poly.xml", scale)
    where = f" inside {','.join(f'{v:.6f}' for v in bbox)}" if bbox else ""
    meta = {
        "name": name,
        "description": (
            f"Imported from OpenStreetMap ({osm_file.name}{where}) with netconvert and polyconvert, "
            f"scaled by {scale}: {n_edges} road edges, {n_buildings} buildings."
        ),
        "scale": scale,
        "source": f"{osm_file.name}{where}",
        "licence": "ODbL 1.0, (c) OpenStreetMap contributors (https://www.openstreetmap.org/copyright)",
    }
    atomic_write_text(staged / "network.yaml", yaml.safe_dump(meta, sort_keys=False))
    return n_nodes, n_edges, n_buildings


def _check_conflicts(
    staged: Path, osm_file: Path, bbox: tuple[float, float, float, float] | None
) -> tuple[int, int]:
    """Build folder ``staged`` like a shipped network and count its lane paths and the pairs of them
    that cross or merge; none is an error (the sampler would have no encounter to plan)."""
    src = resolve_network(staged)
    build_network(src)
    network = load_network(src)
    paths = enumerate_paths(network, max_paths=MAX_LANE_PATHS)
    pairs = [p for p in conflicting_pairs(paths, VEHICLE_WIDTH_M) if p.kind != EncounterKind.FOLLOWING]
    if not pairs:
        raise NetworkError(
            f"{osm_file}: the imported roads give {len(paths)} lane paths but no crossing or merging "
            "pair of them" + (" (try a larger --bbox)" if bbox else "")
        )
    return len(paths), len(pairs)
