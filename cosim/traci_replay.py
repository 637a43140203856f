"""Replay an exported run in SUMO's own ``sumo`` or ``sumo-gui`` through TraCI.

``sightline export-sumo`` writes a folder with the network, the building polygons, a ``.sumocfg``, a
gui-settings file and ``replay.json`` (the files the replay loads, the run's per-step speed commands,
vehicle type, speed and lane-change modes), and copies this file into it as ``replay.py``. Then either of

    sightline replay FOLDER [--gui] [--out DIR]
    python FOLDER/replay.py [--gui] [--out DIR]

drives the standalone binary with the recorded commands exactly as ``cosim.session.SumoSession`` drove
libsumo: insert both cars at speed 0, one step, then per step each present car's commanded speed and
``simulationStep()``. A run's parked and waiting vehicles are SUMO's own (vehicles of the routes file,
standing from time 0 in their parking areas or at their stop lines): the replay neither commands nor
records nor compares them. With ``--out`` SUMO writes its own ``--collision-output`` and ``--fcd-output``
into a private folder inside it, and each file then takes its place in ``--out`` by :func:`os.replace`
(a link planted there is replaced, never written through). The replay compares its positions with the
folder's recorded FCD (the sensor frames) and reports the largest difference.

SUMO is started on a command line built here, never on the folder's ``.sumocfg`` (that file is for a
person opening the folder in ``sumo-gui``): only the network, routes and additional files
``replay.json`` names, each a plain file name inside the folder, the run options below and the
outputs the replay chooses. Every XML file is read with a parser that refuses a DOCTYPE (so no entity
can be declared: no entity bomb, no external entity) and ``<include>`` elements.

This module is standalone on purpose (the standard library and ``traci``; with only the eclipse-sumo
wheel installed, ``traci`` comes from the wheel's ``tools/`` folder), so the copied ``replay.py`` runs
without Sightline.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final
from xml.parsers import expat

REPLAY_FILE = "replay.json"
REPLAY_FORMAT: Final = "sightline-replay"
REPLAY_VERSION: Final = 2
GUI_VIEW = "View #0"
GUI_ZOOM = 500.0
"""sumo-gui zoom (percent) while following the ego: a QCar intersection and its corner buildings in view."""
GUI_SCHEME = "real world"
"""sumo-gui colour scheme of the replay (buildings filled)."""
GUI_DELAY_FACTOR = 1.0
"""sumo-gui's delay per step as a multiple of the step length (1.0: real time)."""

SUMO_RUN_OPTIONS: tuple[tuple[str, str], ...] = (
    ("collision.check-junctions", "true"),
    ("collision.mingap-factor", "0"),
    ("collision.action", "warn"),
    ("time-to-teleport", "-1"),
    ("seed", "0"),
)
"""SUMO options every run uses (beside the network and step length): :class:`cosim.session.SumoSession`
starts libsumo with them and the replay passes them to the ``sumo`` binary, so a replay checks
collisions the way the run did. Defined here, where the copied ``replay.py`` (standard library only)
has them too."""

FILE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")
"""A file ``replay.json`` names: a plain name in the folder (no ``/``, no ``..``, no ``,``)."""
MAX_XML_BYTES = 64 * 2**20
"""The largest XML file the replay reads (a network, routes, polygons, FCD)."""
FILE_FIELDS = ("net_file", "route_file", "additional_files", "fcd_file")
"""``replay.json``'s fields that name files of the folder (``additional_files`` a list)."""


class ReplayError(Exception):
    """A replay folder that cannot be replayed (missing or broken files); one line, naming the file."""


@dataclass(frozen=True)
class ReplayResult:
    """What a replay saw, per SUMO step after the insertion step.

    ``times_s[i]`` is the time SUMO's outputs give the state after step ``i`` (the clock minus one step
    length, as ``SumoSession.step`` reports it); ``front[vid][i]`` is that car's front bumper
    ``(x_m, y_m, angle_deg)`` from ``vehicle.getPosition``/``getAngle``, None once it has left.
    ``collisions`` are TraCI's ``(time_s, collider, victim)``; ``max_fcd_error_m`` is the largest
    distance between a replayed and a recorded front bumper over the folder's FCD timesteps (NaN if
    the folder has no FCD file).
    """

    times_s: list[float]
    front: dict[str, list[tuple[float, float, float] | None]]
    collisions: list[tuple[float, str, str]]
    max_fcd_error_m: float
    collision_output: Path | None


def _traci() -> Any:
    try:
        import traci
    except ImportError:
        try:
            import sumo
        except ImportError:
            raise ReplayError("traci not found: install eclipse-sumo (pip install eclipse-sumo)") from None
        sys.path.append(os.path.join(sumo.SUMO_HOME, "tools"))
        import traci
    return traci


def find_binary(name: str) -> str:
    """A SUMO executable (``sumo``, ``sumo-gui``, ``netconvert``, ...) from the eclipse-sumo wheel, else
    from PATH."""
    try:
        import sumo

        candidate = Path(sumo.SUMO_HOME) / "bin" / name
        if candidate.exists():
            return str(candidate)
    except ImportError:
        pass
    found = shutil.which(name)
    if found is None:
        raise ReplayError(f"{name}: SUMO executable not found (install eclipse-sumo)")
    return found


class _RefusedError(Exception):
    """A construct the guarded parser refuses."""


def _refuse_doctype(*_: object) -> None:
    raise _RefusedError("a DOCTYPE or entity declaration (refused: an exported file has none)")


def parse_xml(path: Path, root_tag: str) -> ET.Element:
    """The XML file ``path``, whose root must be ``<root_tag>``. It is first read by a bare expat
    parser that refuses a DOCTYPE and any entity declaration (so nothing can expand: no entity bomb,
    no external entity), and at most :data:`MAX_XML_BYTES`; an ``<include>`` anywhere is refused (SUMO
    would load the file it names). Problems are one-line :class:`ReplayError` naming ``path``."""
    path = Path(path)
    try:
        if not path.is_file():
            raise ReplayError(f"{path}: not found (or not a file)")
        size = path.stat().st_size
        if size > MAX_XML_BYTES:
            raise ReplayError(f"{path}: {size} bytes, more than the {MAX_XML_BYTES} an exported file has")
        data = path.read_bytes()
    except OSError as exc:
        raise ReplayError(f"{path}: unreadable ({exc.strerror or exc})") from None
    checker = expat.ParserCreate()
    checker.StartDoctypeDeclHandler = _refuse_doctype
    checker.EntityDeclHandler = _refuse_doctype
    try:
        checker.Parse(data, True)
        root = ET.fromstring(data)
    except _RefusedError as exc:
        raise ReplayError(f"{path}: {exc}") from None
    except (expat.ExpatError, ET.ParseError) as exc:
        raise ReplayError(f"{path}: broken XML ({exc})") from None
    if root.tag != root_tag:
        raise ReplayError(f"{path}: expected a <{root_tag}> root, got <{root.tag}>")
    if any(el.tag == "include" for el in root.iter()):
        raise ReplayError(f"{path}: <include> is refused (an exported file has none)")
    return root


def folder_file(folder: Path, name: object, field: str) -> Path:
    """The file ``name`` (``replay.json``'s ``field``) of ``folder``: a plain file name
    (:data:`FILE_NAME`) of an existing file whose real path is inside ``folder``."""
    path = Path(folder) / REPLAY_FILE
    if not isinstance(name, str) or not FILE_NAME.match(name) or name in (".", ".."):
        raise ReplayError(f"{path}: '{field}' {name!r}: expected a file name in the folder, not a path")
    base = Path(folder).resolve()
    target = (base / name).resolve()
    if target.parent != base:
        raise ReplayError(f"{path}: '{field}' {name!r}: leads outside {base}")
    if not target.is_file():
        raise ReplayError(f"{base / name}: not found (named by {path}'s '{field}')")
    return target


def load_replay(folder: Path) -> dict[str, Any]:
    """The folder's ``replay.json``, checked for the fields the replay uses (without Sightline; the
    ``sightline replay`` command checks it fully against ``cosim.replay_spec.ReplaySpec`` first)."""
    path = Path(folder) / REPLAY_FILE
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ReplayError(f"{path}: not found (a folder written by `sightline export-sumo`)") from None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ReplayError(f"{path}: unreadable ({' '.join(str(exc).split())})") from None
    if not isinstance(spec, dict) or spec.get("format") != REPLAY_FORMAT:
        raise ReplayError(f"{path}: expected a '{REPLAY_FORMAT}' file")
    if spec.get("version") != REPLAY_VERSION:
        raise ReplayError(
            f"{path}: version {spec.get('version')!r}, expected {REPLAY_VERSION} (export the run again)"
        )
    for key in ("run_id", "net_file", "route_file", "step_length_s", "type_id", "speed_mode", "vehicles"):
        if key not in spec:
            raise ReplayError(f"{path}: missing field '{key}'")
    step = spec["step_length_s"]
    if not isinstance(step, (int, float)) or not math.isfinite(step) or step <= 0:
        raise ReplayError(f"{path}: 'step_length_s' must be a finite length > 0, got {step!r}")
    vehicles = spec["vehicles"]
    if not isinstance(vehicles, list) or not vehicles:
        raise ReplayError(f"{path}: 'vehicles' must be a non-empty list")
    n = None
    for v in vehicles:
        for key in ("id", "route_id", "depart_lane", "depart_pos_m", "speeds_mps"):
            if not isinstance(v, dict) or key not in v:
                raise ReplayError(f"{path}: a vehicle lacks '{key}'")
        speeds = v["speeds_mps"]
        if not isinstance(speeds, list) or not all(
            isinstance(s, (int, float)) and math.isfinite(s) and s >= 0 for s in speeds
        ):
            raise ReplayError(f"{path}: vehicle {v['id']}: 'speeds_mps' must be finite speeds >= 0")
        if n is not None and len(speeds) != n:
            raise ReplayError(f"{path}: the vehicles' speed lists differ in length")
        n = len(speeds)
    for field in FILE_FIELDS:
        names = spec.get(field) or []
        for name in names if isinstance(names, list) else [names]:
            folder_file(folder, name, field)
    return spec


def read_fcd(path: Path) -> dict[tuple[float, str], tuple[float, float]]:
    """A recorded FCD file (:func:`parse_xml`): ``(time_s rounded to 1 ms, vehicle id) -> (x_m, y_m)``
    of each vehicle's front bumper; a missing or non-finite number is a :class:`ReplayError`."""
    out = {}
    for step in parse_xml(path, "fcd-export").iter("timestep"):
        for veh in step.iter("vehicle"):
            try:
                t, x, y = (float(v) for v in (step.get("time", ""), veh.get("x", ""), veh.get("y", "")))
            except ValueError:
                t = x = y = math.nan
            if not all(math.isfinite(v) for v in (t, x, y)) or veh.get("id") is None:
                raise ReplayError(
                    f"{path}: timestep {step.get('time')!r}: vehicle {veh.get('id')!r} needs an id and "
                    "finite time, x and y"
                )
            out[(round(t, 3), str(veh.get("id")))] = (x, y)
    return out


def output_names(run_id: int) -> tuple[str, str]:
    """The names of SUMO's collision and FCD outputs for run ``run_id``."""
    stem = f"run{int(run_id)}"
    return f"{stem}.collisions.xml", f"{stem}.fcd.xml"


def replay(
    folder: Path,
    gui: bool = False,
    out: Path | None = None,
    binary: str | None = None,
    track: str | None = None,
    spec: dict[str, Any] | None = None,
) -> ReplayResult:
    """Drive ``sumo`` (``gui``: ``sumo-gui``) through the run of export folder ``folder``.

    ``out``: an existing folder for SUMO's ``--collision-output`` and ``--fcd-output`` (precision 6),
    written into a private folder inside it first and moved in file by file; ``track``: the vehicle
    the GUI view follows (default: the export's ego); ``spec``: ``replay.json``'s content already
    checked (default: :func:`load_replay`). The recorded FCD is read before SUMO starts.
    """
    folder = Path(folder).resolve()
    spec = load_replay(folder) if spec is None else spec
    fcd = spec.get("fcd_file")
    recorded = read_fcd(folder_file(folder, fcd, "fcd_file")) if fcd else {}
    traci = _traci()
    out = None if out is None else Path(out).resolve()
    work = None if out is None else Path(tempfile.mkdtemp(dir=out, prefix=".sumo-", suffix=".tmp"))
    try:
        cmd = _sumo_command(spec, gui, work, binary)
        dt_ms = round(float(spec["step_length_s"]) * 1000.0)
        sumo = _start(traci, cmd, folder)
        try:
            trace = _drive(traci, spec, dt_ms, gui, track, folder, sumo)
        finally:
            _close(traci, sumo)
        collision_file = None
        if work is not None and out is not None:
            _move_outputs(work, out)
            collision_file = out / output_names(spec["run_id"])[0]
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    err = _max_fcd_error_m(recorded, trace)
    return ReplayResult(trace.times_s, trace.front, trace.collisions, err, collision_file)


def _move_outputs(work: Path, out: Path) -> None:
    """Every file SUMO wrote into the private folder ``work`` takes its place in ``out``
    (:func:`os.replace`: a link there is replaced, not followed)."""
    for entry in sorted(work.iterdir()):
        if entry.is_file() and not entry.is_symlink():
            try:
                os.replace(entry, out / entry.name)
            except OSError as exc:
                raise ReplayError(f"{out / entry.name}: cannot be replaced ({exc.strerror or exc})") from None


CONNECT_TIMEOUT_S = 60.0
"""How long the replay waits for the started ``sumo`` to accept its TraCI connection."""


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("localhost", 0))
        return int(sock.getsockname()[1])


class _Sumo:
    """A started ``sumo``: the process and the last lines it wrote to stderr (read by a thread, so a
    chatty SUMO never blocks on a full pipe; its error becomes part of the replay's one-line error)."""

    def __init__(self, cmd: list[str], folder: Path) -> None:
        self.proc = subprocess.Popen(cmd, cwd=folder, stderr=subprocess.PIPE)
        self.lines: collections.deque[str] = collections.deque(maxlen=50)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for raw in self.proc.stderr or ():
            self.lines.append(" ".join(raw.decode("utf-8", "replace").split()))

    def error(self) -> str:
        """SUMO's last ``Error:`` line (else its last line), or "" if it said nothing."""
        self._reader.join(timeout=1.0 if self.proc.poll() is not None else 0.0)
        lines = [line for line in self.lines if line]
        errors = [line for line in lines if line.startswith("Error:")]
        return (errors or lines or [""])[-1]

    def end(self) -> None:
        """Wait for SUMO to exit (it does once the connection closes); kill it if it does not."""
        if self.proc.poll() is None:
            try:
                self.proc.wait(timeout=CONNECT_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _start(traci: Any, cmd: list[str], folder: Path, attempts: int = 3) -> _Sumo:
    """Start ``cmd`` in ``folder`` with a free ``--remote-port`` and connect to it. ``traci.start``
    would print " Retrying in 1 seconds" (and wait a second) whenever SUMO is not listening yet; this
    polls quietly instead (``traci.init`` with no retries of its own), and tries another port if SUMO
    exits (the port was taken in between). A SUMO that fails to load accepts the connection and closes
    it: that ends the polling, and its error message is the :class:`ReplayError`'s."""
    for _ in range(attempts):
        port = _free_port()
        sumo = _Sumo([*cmd, "--remote-port", str(port)], folder)
        proc = sumo.proc
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while proc.poll() is None and time.monotonic() < deadline:
            try:
                traci.init(port=port, numRetries=0, proc=proc)
                return sumo
            except traci.exceptions.FatalTraCIError as exc:
                if not str(exc).startswith("Could not connect"):
                    _close(traci, sumo)
                    raise ReplayError(f"{folder}: SUMO did not start ({sumo.error() or exc})") from None
                time.sleep(0.02)
            except (traci.exceptions.TraCIException, OSError):
                time.sleep(0.02)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
            raise ReplayError(f"{folder}: SUMO did not accept a TraCI connection in {CONNECT_TIMEOUT_S:g} s")
        if sumo.error().startswith("Error:"):
            break
    raise ReplayError(f"{folder}: SUMO did not start (exit code {proc.returncode}: {sumo.error()})")


def _close(traci: Any, sumo: _Sumo) -> None:
    """Close the connection (SUMO writes its outputs and exits); a SUMO that has gone or hangs is
    ended."""
    with contextlib.suppress(traci.exceptions.FatalTraCIError, traci.exceptions.TraCIException, OSError):
        traci.close()
    sumo.end()


def _sumo_command(spec: dict[str, Any], gui: bool, work: Path | None, binary: str | None) -> list[str]:
    """The ``sumo``/``sumo-gui`` command line, run in the export folder: the files ``spec`` names (plain
    names, checked), its step length, :data:`SUMO_RUN_OPTIONS` and, with the private folder ``work``,
    the collision and FCD outputs there."""
    step_s = float(spec["step_length_s"])
    cmd = [binary or find_binary("sumo-gui" if gui else "sumo")]
    cmd += ["--net-file", str(spec["net_file"]), "--route-files", str(spec["route_file"])]
    if spec.get("additional_files"):
        cmd += ["--additional-files", ",".join(str(n) for n in spec["additional_files"])]
    cmd += ["--step-length", repr(step_s)]
    cmd += [arg for key, value in SUMO_RUN_OPTIONS for arg in (f"--{key}", value)]
    cmd += ["--no-step-log", "true", "--duration-log.disable", "true"]
    if work is not None:
        collisions, fcd = output_names(spec["run_id"])
        cmd += ["--collision-output", str(work / collisions)]
        cmd += ["--fcd-output", str(work / fcd), "--precision", "6"]
    if gui:
        cmd += ["--start", "true", "--quit-on-end", "true"]
        cmd += ["--delay", f"{GUI_DELAY_FACTOR * step_s * 1000.0:.0f}"]
    return cmd


@dataclass
class _Trace:
    """What the replay records after each ``simulationStep()`` (see :class:`ReplayResult`)."""

    ids: list[str]
    times_s: list[float]
    front: dict[str, list[tuple[float, float, float] | None]]
    collisions: list[tuple[float, str, str]]

    def advance(self, traci: Any, dt_ms: int) -> set[str]:
        """One SUMO step; records its output time (clock minus one step of ``dt_ms`` milliseconds, in
        whole milliseconds), each car's front bumper and TraCI's collisions; returns the cars present."""
        traci.simulationStep()
        t = (round(traci.simulation.getTime() * 1000.0) - dt_ms) / 1000.0
        self.times_s.append(t)
        present = set(traci.vehicle.getIDList())
        for vid in self.ids:
            if vid in present:
                x, y = traci.vehicle.getPosition(vid)
                self.front[vid].append((float(x), float(y), float(traci.vehicle.getAngle(vid))))
            else:
                self.front[vid].append(None)
        self.collisions.extend((t, c.collider, c.victim) for c in traci.simulation.getCollisions())
        return present


def _drive(
    traci: Any, spec: dict[str, Any], dt_ms: int, gui: bool, track: str | None, folder: Path, sumo: _Sumo
) -> _Trace:
    """The run itself, as ``SumoSession`` drove libsumo: insert every car at speed 0 with the export's
    type and modes, one step, then per step each present car's commanded speed and a step. With
    ``gui`` the view follows ``track`` (default the export's ego) from the first step. A TraCI error
    is a one-line :class:`ReplayError` naming ``folder`` and the vehicle (or the step)."""
    vehicles = spec["vehicles"]
    where = "inserting the vehicles"
    try:
        for v in vehicles:
            where = f"vehicle {v['id']}"
            traci.vehicle.add(
                str(v["id"]),
                str(v["route_id"]),
                typeID=str(spec["type_id"]),
                depart="now",
                departLane=str(int(v["depart_lane"])),
                departPos=repr(float(v["depart_pos_m"])),
                departSpeed="0",
            )
            traci.vehicle.setSpeedMode(str(v["id"]), int(spec["speed_mode"]))
            traci.vehicle.setLaneChangeMode(str(v["id"]), int(spec.get("lane_change_mode", 0)))
        ids = [str(v["id"]) for v in vehicles]
        speeds = {str(v["id"]): [float(s) for s in v["speeds_mps"]] for v in vehicles}
        trace = _Trace(ids, [], {vid: [] for vid in ids}, [])
        where = "the insertion step"
        present = trace.advance(traci, dt_ms)
        if gui:
            where = "the GUI view"
            traci.gui.setSchema(GUI_VIEW, GUI_SCHEME)
            target = track or str(spec.get("ego_id", ids[0]))
            if target in present:
                traci.gui.trackVehicle(GUI_VIEW, target)
                traci.gui.setZoom(GUI_VIEW, float(spec.get("gui_zoom", GUI_ZOOM)))
        for n in range(len(speeds[ids[0]])):
            for vid in ids:
                if vid in present:
                    where = f"vehicle {vid}, step {n + 1}"
                    traci.vehicle.setSpeed(vid, speeds[vid][n])
            where = f"step {n + 1}"
            present = trace.advance(traci, dt_ms)
    except traci.exceptions.TraCIException as exc:
        raise ReplayError(f"{folder}: {where}: SUMO refused it ({' '.join(str(exc).split())})") from None
    except traci.exceptions.FatalTraCIError as exc:
        sumo.end()
        raise ReplayError(f"{folder}: {where}: SUMO stopped ({sumo.error() or exc})") from None
    return trace


def _max_fcd_error_m(recorded: dict[tuple[float, str], tuple[float, float]], trace: _Trace) -> float:
    """Largest distance (m) between a recorded front bumper and the replayed one at the same time;
    inf if a recorded car is missing from the replay at a recorded time, NaN without a recording."""
    if not recorded:
        return math.nan
    index = {t: i for i, t in enumerate(trace.times_s)}
    front = trace.front
    err = 0.0
    for (t, vid), (x, y) in recorded.items():
        i = index.get(t)
        got = front.get(vid, [])[i] if i is not None and vid in front else None
        if got is None:
            return math.inf
        err = max(err, math.hypot(got[0] - x, got[1] - y))
    return err


def summary(result: ReplayResult) -> str:
    """Lines for a person: steps, collisions and agreement with the recorded frames."""
    lines = [f"replayed {len(result.times_s)} SUMO steps (to t = {result.times_s[-1]:.3f} s)"]
    if result.collisions:
        t, a, b = result.collisions[0]
        lines.append(f"SUMO collision at {t:.3f} s: {a} hit {b}")
    else:
        lines.append("no collision")
    if not math.isnan(result.max_fcd_error_m):
        lines.append(f"largest distance to the recorded frames: {result.max_fcd_error_m * 1000:.3f} mm")
    if result.collision_output is not None:
        lines.append(f"SUMO outputs in {result.collision_output.parent}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python replay.py [--gui] [--out DIR] [--track ID]`` in (or naming) an exported folder."""
    parser = argparse.ArgumentParser(description="Replay an exported Sightline run in SUMO (TraCI).")
    parser.add_argument("folder", nargs="?", default=str(Path(__file__).resolve().parent))
    parser.add_argument("--gui", action="store_true", help="run sumo-gui instead of sumo")
    parser.add_argument("--out", help="existing folder for SUMO's collision and FCD outputs")
    parser.add_argument("--track", help="vehicle the GUI view follows")
    args = parser.parse_args(argv)
    if args.out is not None and not Path(args.out).is_dir():
        print(f"error: --out {args.out}: not an existing folder", file=sys.stderr)
        return 2
    try:
        result = replay(Path(args.folder), args.gui, Path(args.out) if args.out else None, track=args.track)
    except ReplayError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(summary(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
