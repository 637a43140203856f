"""Replay an exported run in SUMO's own ``sumo`` or ``sumo-gui`` through TraCI.

``sightline export-sumo`` writes a folder with the network, the building polygons, a ``.sumocfg``, a
gui-settings file and ``replay.json`` (the run's per-step speed commands, vehicle type, speed and
lane-change modes), and copies this file into it as ``replay.py``. Then either of

    sightline replay FOLDER [--gui] [--out DIR]
    python FOLDER/replay.py [--gui] [--out DIR]

drives the standalone binary with the recorded commands exactly as ``cosim.session.SumoSession`` drove
libsumo: insert both cars at speed 0, one step, then per step each present car's commanded speed and
``simulationStep()``. With ``--out`` SUMO writes its own ``--collision-output`` and ``--fcd-output``
there. The replay compares its positions with the folder's recorded FCD (the sensor frames) and
reports the largest difference.

This module is standalone on purpose (the standard library and ``traci``; with only the eclipse-sumo
wheel installed, ``traci`` comes from the wheel's ``tools/`` folder), so the copied ``replay.py`` runs
without Sightline.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPLAY_FILE = "replay.json"
REPLAY_FORMAT = "sightline-replay"
REPLAY_VERSION = 1
GUI_VIEW = "View #0"
GUI_ZOOM = 500.0
"""sumo-gui zoom (percent) while following the ego: a QCar intersection and its corner buildings in view."""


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


def load_replay(folder: Path) -> dict[str, Any]:
    """The folder's ``replay.json``, checked for the fields the replay uses."""
    path = Path(folder) / REPLAY_FILE
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ReplayError(f"{path}: not found (a folder written by `sightline export-sumo`)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReplayError(f"{path}: unreadable ({' '.join(str(exc).split())})") from None
    if not isinstance(spec, dict) or spec.get("format") != REPLAY_FORMAT:
        raise ReplayError(f"{path}: expected a '{REPLAY_FORMAT}' file")
    if spec.get("version") != REPLAY_VERSION:
        raise ReplayError(f"{path}: version {spec.get('version')!r}, expected {REPLAY_VERSION}")
    for key in ("sumocfg", "step_length_s", "type_id", "speed_mode", "lane_change_mode", "vehicles"):
        if key not in spec:
            raise ReplayError(f"{path}: missing field '{key}'")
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
    if not (Path(folder) / str(spec["sumocfg"])).is_file():
        raise ReplayError(f"{Path(folder) / str(spec['sumocfg'])}: not found")
    return spec


def _recorded_fcd(folder: Path, spec: dict[str, Any]) -> dict[tuple[float, str], tuple[float, float]]:
    name = spec.get("fcd_file")
    if not name or not (Path(folder) / name).is_file():
        return {}
    out = {}
    for step in ET.parse(Path(folder) / name).getroot().iter("timestep"):
        t = round(float(step.get("time", "nan")), 3)
        for veh in step.iter("vehicle"):
            out[(t, str(veh.get("id")))] = (float(veh.get("x", "nan")), float(veh.get("y", "nan")))
    return out


def replay(
    folder: Path,
    gui: bool = False,
    out: Path | None = None,
    binary: str | None = None,
    track: str | None = None,
) -> ReplayResult:
    """Drive ``sumo`` (``gui``: ``sumo-gui``) through the run of export folder ``folder``.

    ``out``: an existing folder for SUMO's ``--collision-output`` and ``--fcd-output`` (precision 6);
    ``track``: the vehicle the GUI view follows (default: the export's ego).
    """
    folder = Path(folder).resolve()
    spec = load_replay(folder)
    traci = _traci()
    cmd, collision_file = _sumo_command(folder, spec, gui, out, binary)
    dt_ms = round(float(spec["step_length_s"]) * 1000.0)
    _start(traci, cmd, folder / str(spec["sumocfg"]))
    try:
        trace = _drive(traci, spec, dt_ms, gui, track)
    finally:
        traci.close()
    err = _max_fcd_error_m(_recorded_fcd(folder, spec), trace)
    return ReplayResult(trace.times_s, trace.front, trace.collisions, err, collision_file)


CONNECT_TIMEOUT_S = 60.0
"""How long the replay waits for the started ``sumo`` to accept its TraCI connection."""


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("localhost", 0))
        return int(sock.getsockname()[1])


def _start(traci: Any, cmd: list[str], sumocfg: Path, attempts: int = 3) -> None:
    """Start ``cmd`` with a free ``--remote-port`` and connect to it. ``traci.start`` would print
    " Retrying in 1 seconds" (and wait a second) whenever SUMO is not listening yet; this polls
    quietly instead (``traci.init`` with no retries of its own), and tries another port if SUMO
    exits (the port was taken in between)."""
    for _ in range(attempts):
        port = _free_port()
        proc = subprocess.Popen([*cmd, "--remote-port", str(port)])
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while proc.poll() is None and time.monotonic() < deadline:
            try:
                traci.init(port=port, numRetries=0, proc=proc)
                return
            except (traci.exceptions.FatalTraCIError, traci.exceptions.TraCIException, OSError):
                time.sleep(0.02)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
            raise ReplayError(f"{sumocfg}: SUMO did not accept a TraCI connection in {CONNECT_TIMEOUT_S:g} s")
    raise ReplayError(f"{sumocfg}: SUMO did not start (exit code {proc.returncode}; see its messages above)")


def _sumo_command(
    folder: Path, spec: dict[str, Any], gui: bool, out: Path | None, binary: str | None
) -> tuple[list[str], Path | None]:
    """The ``sumo``/``sumo-gui`` command line for the folder's ``.sumocfg`` and, with ``out``, the
    collision output file it names (SUMO's own outputs go there; None without ``out``)."""
    stem = Path(str(spec["sumocfg"])).stem
    cmd = [binary or find_binary("sumo-gui" if gui else "sumo"), "-c", str(folder / spec["sumocfg"])]
    cmd += ["--no-step-log", "true", "--duration-log.disable", "true"]
    collision_file = None
    if out is not None:
        out = Path(out).resolve()
        collision_file = out / f"{stem}.collisions.xml"
        cmd += ["--collision-output", str(collision_file)]
        cmd += ["--fcd-output", str(out / f"{stem}.fcd.xml"), "--precision", "6"]
    if gui:
        cmd += ["--start", "true", "--quit-on-end", "true"]
    return cmd, collision_file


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


def _drive(traci: Any, spec: dict[str, Any], dt_ms: int, gui: bool, track: str | None) -> _Trace:
    """The run itself, as ``SumoSession`` drove libsumo: insert every car at speed 0 with the export's
    type and modes, one step, then per step each present car's commanded speed and a step. With
    ``gui`` the view follows ``track`` (default the export's ego) from the first step."""
    vehicles = spec["vehicles"]
    for v in vehicles:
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
        traci.vehicle.setLaneChangeMode(str(v["id"]), int(spec["lane_change_mode"]))
    ids = [str(v["id"]) for v in vehicles]
    speeds = {str(v["id"]): [float(s) for s in v["speeds_mps"]] for v in vehicles}
    trace = _Trace(ids, [], {vid: [] for vid in ids}, [])
    present = trace.advance(traci, dt_ms)
    if gui:
        target = track or str(spec.get("ego_id", ids[0]))
        if target in present:
            traci.gui.trackVehicle(GUI_VIEW, target)
            traci.gui.setZoom(GUI_VIEW, float(spec.get("gui_zoom", GUI_ZOOM)))
    for n in range(len(speeds[ids[0]])):
        for vid in ids:
            if vid in present:
                traci.vehicle.setSpeed(vid, speeds[vid][n])
        present = trace.advance(traci, dt_ms)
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
