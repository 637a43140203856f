"""Network folders: discovery, validation, reproducible cached ``netconvert`` builds and geometry.

A network is a folder holding plain SUMO sources (``*.nod.xml``, ``*.edg.xml``, optional ``*.con.xml``),
building footprints as a SUMO polygon file (``*.poly.xml``) and an optional ``network.yaml``
(name, description, scale, extra netconvert options). Shipped networks live in ``sumo_nets/``; any
other folder with the same files can be named by path.

netconvert runs with ``--offset.disable-normalization`` so the built network keeps the source
coordinates and the polygon file needs no offset.
"""

from __future__ import annotations

import atexit
import hashlib
import re
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import shapely
from numpy.typing import NDArray
from pydantic import Field, ValidationError, field_validator

from sightline.core.bundles import Files, files_digest, read_files, write_files
from sightline.core.config import FrozenModel, format_validation_error, read_yaml_mapping
from sightline.core.outputs import NAME_PATTERN, contained
from sightline.core.writing import atomic_path, atomic_write_text
from sightline.cosim.errors import NetworkError
from sightline.sensors.geometry import Footprints

FloatArray = NDArray[np.float64]

NETS_ROOT = Path(__file__).resolve().parents[1] / "sumo_nets"
BASE_NETCONVERT_OPTIONS: tuple[str, ...] = (
    "--offset.disable-normalization",
    "true",
    "--no-turnarounds",
    "true",
    "--default.junctions.radius",
    "0.6",
    "--junctions.internal-link-detail",
    "20",
    "--junctions.corner-detail",
    "5",
    "--default.lanewidth",
    "0.35",
    "--no-warnings",
    "true",
)


NETCONVERT_WRITE_OPTIONS = re.compile(
    r"^(-[cCsnexitopl]|--?.*(file|output|save|log|prefix|configuration|write|dir|input|heightmap"
    r"|reserved-ids|kept-ids).*)$"
)
"""netconvert options that name files or folders to read or write (every option whose argument
``netconvert --help`` calls FILE or DIR, and their one-letter forms): refused in ``network.yaml``, so
the build reads only the folder's own sources and writes exactly one file, inside its ``.build/``."""


class NetworkMeta(FrozenModel):
    """Contents of ``network.yaml``."""

    name: str = Field(
        pattern=NAME_PATTERN.pattern,
        description="Network name used on the command line (a name, not a path).",
    )
    description: str = Field(default="", description="One paragraph for `sightline nets list`.")
    scale: float = Field(default=0.1, gt=0, le=1, description="Model scale (0.1 = QCar, 1/10; 1: full size).")
    netconvert_options: tuple[str, ...] = Field(
        default=(), description="Extra netconvert arguments appended to the defaults."
    )
    source: str = Field(default="", description="Where the sources come from (e.g. an OSM extract).")
    licence: str = Field(default="", description="Licence of the source data (OSM: ODbL 1.0).")

    @field_validator("netconvert_options")
    @classmethod
    def _no_file_options(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        for option in value:
            flag = option.split("=", 1)[0]
            if flag.startswith("-") and NETCONVERT_WRITE_OPTIONS.match(flag):
                raise ValueError(
                    f"{flag}: netconvert options that name input or output files are not allowed "
                    "(the build writes only <folder>/.build/<name>.net.xml)"
                )
        return value


@dataclass(frozen=True)
class NetworkSource:
    """A validated network folder (sources only; nothing built yet)."""

    folder: Path
    meta: NetworkMeta
    nodes: tuple[Path, ...]
    edges: tuple[Path, ...]
    connections: tuple[Path, ...]
    polygons: tuple[Path, ...]

    @property
    def name(self) -> str:
        return self.meta.name


def sumo_binary(name: str) -> str:
    """Path of a SUMO executable (``sumo``, ``netconvert``) from the eclipse-sumo wheel or PATH
    (:func:`cosim.traci_replay.find_binary`, which the standalone replay script carries too)."""
    from sightline.cosim.traci_replay import ReplayError, find_binary

    try:
        return find_binary(name)
    except ReplayError as exc:
        raise NetworkError(str(exc)) from None


def available_networks(root: Path = NETS_ROOT) -> list[str]:
    """Names of the network folders under ``root`` (folders holding a ``*.nod.xml``)."""
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir() if p.is_dir() and any(p.glob("*.nod.xml")))


def _check_xml(path: Path, root_tag: str) -> None:
    if not path.is_file():  # a folder, a dangling link, a FIFO (reading one would wait for ever)
        raise NetworkError(f"{path}: not a regular file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise NetworkError(f"{path}: broken XML ({exc})") from None
    except OSError as exc:
        raise NetworkError(f"{path}: cannot be read ({exc.strerror})") from None
    if root.tag != root_tag:
        raise NetworkError(f"{path}: expected a <{root_tag}> root element, got <{root.tag}>")


def resolve_network(name_or_path: str | Path, root: Path = NETS_ROOT) -> NetworkSource:
    """Find and validate a network by name (folder under ``root``) or by folder path.

    Raises:
        NetworkError: unknown name (listing the available ones), missing sources, broken XML or a bad
            ``network.yaml``.
    """
    text = str(name_or_path)
    candidate = Path(text)
    if (root / text).is_dir() and "/" not in text:
        folder = root / text
    elif candidate.is_dir():
        folder = candidate
    else:
        names = ", ".join(available_networks(root)) or "none"
        raise NetworkError(f"unknown network '{text}': not a folder; available networks: {names}")
    folder = folder.resolve()
    nodes = tuple(sorted(folder.glob("*.nod.xml")))
    edges = tuple(sorted(folder.glob("*.edg.xml")))
    if not nodes or not edges:
        raise NetworkError(
            f"{folder}: network folder needs SUMO sources (*.nod.xml and *.edg.xml), found none"
        )
    connections = tuple(sorted(folder.glob("*.con.xml")))
    polygons = tuple(sorted(folder.glob("*.poly.xml")))
    for path in nodes:
        _check_xml(path, "nodes")
    for path in edges:
        _check_xml(path, "edges")
    for path in connections:
        _check_xml(path, "connections")
    for path in polygons:
        _check_xml(path, "additional")
    meta_file = folder / "network.yaml"
    raw: dict[str, object] = {"name": folder.name}
    if meta_file.exists():
        raw = read_yaml_mapping(meta_file, "network.yaml", NetworkError)
        raw.setdefault("name", folder.name)
    try:
        meta = NetworkMeta.model_validate(raw)
    except ValidationError as exc:
        raise NetworkError(format_validation_error(exc, str(meta_file))) from None
    return NetworkSource(folder, meta, nodes, edges, connections, polygons)


def _build_key(src: NetworkSource, options: tuple[str, ...], netconvert: str) -> str:
    version = subprocess.run([netconvert, "--version"], capture_output=True, text=True, check=False).stdout
    digest = hashlib.sha256()
    digest.update(version.splitlines()[0].encode() if version else b"")
    digest.update("\0".join(options).encode())
    for path in src.nodes + src.edges + src.connections:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _strip_header(text: str) -> str:
    """Drop netconvert's generated-on comment (date, paths) so builds are byte-reproducible."""
    start = text.find("<!-- generated on")
    if start >= 0:
        end = text.find("-->", start)
        text = text[:start] + text[end + 3 :].lstrip("\n")
    return text


def build_network(src: NetworkSource, force: bool = False) -> Path:
    """Build ``<folder>/.build/<name>.net.xml`` with netconvert; reused while the sources are unchanged.

    netconvert writes a private temporary file (:func:`core.writing.atomic_path`: workers may build
    at once) that replaces the network once its header is stripped; then the build key is written."""
    netconvert = sumo_binary("netconvert")
    options = BASE_NETCONVERT_OPTIONS + src.meta.netconvert_options
    key = _build_key(src, options, netconvert)
    out_dir = contained(src.folder, ".build")
    net_file = contained(out_dir, f"{src.name}.net.xml")
    stamp = out_dir / "build.key"
    if not force and net_file.exists() and stamp.exists() and stamp.read_text().strip() == key:
        return net_file
    created = not out_dir.exists()
    try:
        out_dir.mkdir(exist_ok=True)
    except OSError as exc:
        raise NetworkError(f"{out_dir}: cannot hold the build ({exc.strerror})") from None
    try:
        with atomic_path(net_file) as tmp:
            cmd = [netconvert]
            for flag, files in (("-n", src.nodes), ("-e", src.edges), ("-x", src.connections)):
                for path in files:
                    cmd += [flag, str(path)]
            cmd += ["-o", str(tmp), *options]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if proc.returncode != 0 or not tmp.exists() or tmp.stat().st_size == 0:
                detail = " ".join((proc.stderr or proc.stdout).split())[:300]
                raise NetworkError(f"{src.folder}: netconvert failed: {detail}")
            tmp.write_text(_strip_header(tmp.read_text()))
    except NetworkError:
        if created:  # a failed first build leaves the folder as it was
            shutil.rmtree(out_dir, ignore_errors=True)
        raise
    atomic_write_text(stamp, key + "\n")
    return net_file


@dataclass(frozen=True)
class NetworkBundle:
    """A built network as a value, for a process that cannot read its folder (a Ray node that does not
    share this machine's files): the folder's name and its files (:func:`network_bundle`)."""

    folder_name: str
    files: Files

    @cached_property
    def digest(self) -> str:
        return files_digest(self.files)


def network_bundle(src: NetworkSource) -> NetworkBundle:
    """``src``'s sources, polygons and ``network.yaml`` with its build (``.build/<name>.net.xml`` and
    the build key, :func:`build_network` first): what :func:`materialize_network` needs to give a
    network that loads, with the same name and lanes, without building again where netconvert is the
    same release."""
    net_file = build_network(src)
    paths = [*src.nodes, *src.edges, *src.connections, *src.polygons, net_file, net_file.parent / "build.key"]
    if (src.folder / "network.yaml").is_file():
        paths.append(src.folder / "network.yaml")
    return NetworkBundle(src.folder.name, read_files(src.folder, paths))


_MATERIALIZED: dict[str, NetworkSource] = {}


def materialize_network(bundle: NetworkBundle) -> NetworkSource:
    """The network of ``bundle`` as a folder of this process: written once per content (its digest)
    into a private temporary folder (:func:`tempfile.mkdtemp`), removed when the process exits, and
    validated as any network folder (:func:`resolve_network`)."""
    if bundle.digest not in _MATERIALIZED:
        base = Path(tempfile.mkdtemp(prefix="sightline-net-"))
        atexit.register(shutil.rmtree, base, True)
        folder = contained(base, bundle.folder_name)
        write_files(folder, bundle.files)
        _MATERIALIZED[bundle.digest] = resolve_network(folder)
    return _MATERIALIZED[bundle.digest]


def _xy(pair: str) -> tuple[float, float]:
    parts = pair.split(",")
    if len(parts) not in (2, 3):
        raise ValueError(pair)
    return float(parts[0]), float(parts[1])


def load_footprints(paths: tuple[Path, ...]) -> Footprints:
    """Building polygons from SUMO polygon files: every ``<poly>`` whose type is ``building`` (or untyped)."""
    polygons: list[FloatArray] = []
    ids: list[str] = []
    for path in paths:
        for poly in ET.parse(path).getroot().iter("poly"):
            if poly.get("type", "building") != "building":
                continue
            pid = poly.get("id")
            try:
                # SUMO shapes are "x,y" or "x,y,z" per point; a building's footprint is its x,y
                pts = [_xy(pair) for pair in poly.get("shape", "").split()]
                arr = np.array(pts, dtype=np.float64).reshape(-1, 2)
            except ValueError:
                raise NetworkError(f"{path}: poly '{pid}': shape must be 'x,y x,y ...' (or x,y,z)") from None
            if not np.isfinite(arr).all():
                raise NetworkError(f"{path}: poly '{pid}': coordinates must be finite numbers")
            if len(arr) >= 2 and np.allclose(arr[0], arr[-1]):
                arr = arr[:-1]
            if len(arr) < 3:
                raise NetworkError(f"{path}: poly '{pid}': a building needs at least 3 points")
            shape = shapely.Polygon(arr)
            if not shape.is_valid or shape.area <= 0:
                why = shapely.is_valid_reason(shape)
                raise NetworkError(f"{path}: poly '{pid}': not a simple polygon with an area ({why})")
            polygons.append(arr)
            ids.append(poly.get("id", f"building{len(ids)}"))
    return Footprints.from_polygons(polygons, ids)


@dataclass(frozen=True)
class Lane:
    """One lane (internal lanes included) of a built network."""

    id: str
    edge_id: str
    index: int
    length_m: float
    width_m: float
    shape: FloatArray
    internal: bool
    outgoing: tuple[tuple[str, str], ...]
    """(next lane id, via internal lane id or "") for each connection leaving the lane."""


@dataclass(frozen=True)
class Network:
    """A built network: the ``.net.xml`` path, its lanes and the building footprints."""

    source: NetworkSource
    net_file: Path
    lanes: dict[str, Lane]
    footprints: Footprints

    @property
    def name(self) -> str:
        return self.source.name

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of lanes and buildings, metres."""
        pts = [lane.shape for lane in self.lanes.values()] + list(self.footprints.polygons)
        allpts = np.concatenate(pts, axis=0)
        lo, hi = allpts.min(axis=0), allpts.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def lane_polylines(self, internal: bool = True) -> list[tuple[FloatArray, float]]:
        """(shape (K, 2), width m) of every lane, for drawing."""
        return [(lane.shape, lane.width_m) for lane in self.lanes.values() if internal or not lane.internal]


def load_network(src: NetworkSource, force_build: bool = False) -> Network:
    """Build (cached) and read a network with its lanes and building footprints. The footprints are
    checked first: a broken polygon file is refused before netconvert runs."""
    footprints = load_footprints(src.polygons)
    net_file = build_network(src, force=force_build)
    try:
        lanes = _read_lanes(net_file)
    except (ET.ParseError, ValueError) as exc:
        raise NetworkError(
            f"{net_file}: not a network netconvert wrote ({' '.join(str(exc).split())}); "
            "rebuild it with `sightline nets build --force`"
        ) from None
    _check_buildings_off_roads(src, lanes, footprints)
    return Network(src, net_file, lanes, footprints)


def _read_lanes(net_file: Path) -> dict[str, Lane]:
    """The lanes of a built ``.net.xml``, each with its outgoing connections."""
    lanes: dict[str, Lane] = {}
    root = ET.parse(net_file).getroot()
    for edge in root.iter("edge"):
        internal = edge.get("function") == "internal"
        for elem in edge.iter("lane"):
            shape = np.array(
                [[float(c) for c in pt.split(",")[:2]] for pt in elem.get("shape", "").split()],
                dtype=np.float64,
            )
            lid = elem.get("id", "")
            lanes[lid] = Lane(
                id=lid,
                edge_id=edge.get("id", ""),
                index=int(elem.get("index", "0")),
                length_m=float(elem.get("length", "0")),
                width_m=float(elem.get("width", "3.2")),
                shape=shape,
                internal=internal,
                outgoing=(),
            )
    outgoing: dict[str, list[tuple[str, str]]] = {}
    for con in root.iter("connection"):
        from_lane = f"{con.get('from')}_{con.get('fromLane')}"
        to_lane = f"{con.get('to')}_{con.get('toLane')}"
        if from_lane in lanes and to_lane in lanes:
            outgoing.setdefault(from_lane, []).append((to_lane, con.get("via", "")))
    for lid, outs in outgoing.items():
        lane = lanes[lid]
        lanes[lid] = Lane(
            lane.id,
            lane.edge_id,
            lane.index,
            lane.length_m,
            lane.width_m,
            lane.shape,
            lane.internal,
            tuple(outs),
        )
    return lanes


def _check_buildings_off_roads(src: NetworkSource, lanes: dict[str, Lane], footprints: Footprints) -> None:
    """A building across a lane's centre line would have cars drive through it: refused, naming both."""
    if not len(footprints):
        return
    tree = shapely.STRtree(
        [shapely.LineString(lane.shape) for lane in lanes.values() if len(lane.shape) >= 2]
    )
    ids = [lid for lid, lane in lanes.items() if len(lane.shape) >= 2]
    for pid, poly in zip(footprints.ids, footprints.polygons, strict=True):
        hits = tree.query(shapely.Polygon(poly), predicate="intersects")
        if len(hits):
            raise NetworkError(
                f"{src.folder}: building '{pid}' covers lane {ids[int(hits[0])]} "
                "(buildings must stand off the roads)"
            )
