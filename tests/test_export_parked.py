"""Parked and waiting vehicles in the exported SUMO scenario (issue 31): ``sightline export-sumo`` of a run
with ``scenario.parked`` writes every static vehicle of the run into the folder, SUMO's own ``sumo``
(opened on the folder's ``.sumocfg``, as a person would) shows each at its place (front bumper within
1 mm, heading to the thousandth of a degree), and ``sightline replay`` still replays the run exactly
with them standing. A runs table whose counts the re-planned run does not match, and a tampered
parking or routes file, are refused with one line.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest

from sightline.cosim import traci_replay
from sightline.cosim.parked import StaticVehicle
from sightline.cosim.replay import open_recording
from sightline.cosim.runner import SimContext, plan_scene, run_generators, sumo_step_s
from sightline.cosim.session import heading_rad_to_sumo_angle
from sightline.studies.cli import main
from tests.hostile import refuses

pytestmark = pytest.mark.sumo

PARKED_SETS = ["scenario.parked.density_per_100m=10", "scenario.parked.waiting_share=0.5"]


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three ground-truth cross4 runs (seed 7) with parked and waiting vehicles."""
    out = tmp_path_factory.mktemp("export_parked") / "d"
    sets = [arg for s in PARKED_SETS for arg in ("--set", s)]
    argv = [
        "simulate",
        "-n",
        "cross4",
        "--runs",
        "3",
        "--seed",
        "7",
        "--out",
        str(out),
        "--no-sensors",
        *sets,
    ]
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def run(data: Path) -> pd.Series:
    """The first run row with both parked and waiting vehicles."""
    runs = pd.read_parquet(data / "runs.parquet")
    both = runs[(runs["status"] == "ok") & (runs["parked_vehicles"] > 0) & (runs["waiting_vehicles"] > 0)]
    assert not both.empty, "no run with parked and waiting vehicles in the fixture"
    return both.iloc[0]


@pytest.fixture(scope="module")
def static(data: Path, run: pd.Series) -> tuple[StaticVehicle, ...]:
    """The run's static vehicles, re-planned from the folder's config and seed."""
    rec = open_recording(data)
    ctx = SimContext.create(rec.source, rec.config, int(run["seed"]), sensing=False)
    return plan_scene(ctx, run_generators(int(run["seed"]), int(run["run_id"]))).static


@pytest.fixture(scope="module")
def exported(data: Path, run: pd.Series) -> Path:
    folder = data.parent / "x"
    assert main(["export-sumo", str(data), "--run-id", str(int(run["run_id"])), "--out", str(folder)]) == 0
    return folder


def _front(v: StaticVehicle) -> tuple[float, float, float]:
    """The front bumper (SUMO's vehicle position) and SUMO angle of a static vehicle, analytically."""
    half = 0.5 * v.length_m
    angle = float(heading_rad_to_sumo_angle(v.heading_rad))
    return v.x_m + half * math.cos(v.heading_rad), v.y_m + half * math.sin(v.heading_rad), angle


def _angle_diff(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def _worst(step: ET.Element, static: tuple[StaticVehicle, ...]) -> tuple[float, float]:
    """Largest front-bumper distance (m) and angle difference (deg) of the static vehicles in one FCD
    timestep; every one must be there."""
    got = {v.get("id"): v for v in step.iter("vehicle")}
    worst_m = worst_deg = 0.0
    for v in static:
        assert v.id in got, f"{v.id} missing at t = {step.get('time')}"
        x, y, angle = _front(v)
        fcd = got[v.id]
        worst_m = max(worst_m, math.hypot(float(fcd.get("x", "nan")) - x, float(fcd.get("y", "nan")) - y))
        worst_deg = max(worst_deg, _angle_diff(float(fcd.get("angle", "nan")), angle))
    return worst_m, worst_deg


def test_the_export_holds_every_static_vehicle(
    exported: Path, run: pd.Series, static: tuple[StaticVehicle, ...]
) -> None:
    stem = f"run{int(run['run_id'])}"
    parked = [v for v in static if v.parking]
    waiting = [v for v in static if not v.parking]
    assert (len(parked), len(waiting)) == (run["parked_vehicles"], run["waiting_vehicles"])
    areas = {a.get("id"): a for a in ET.parse(exported / f"{stem}.parking.add.xml").getroot()}
    assert len(areas) == len(parked)
    routes = ET.parse(exported / f"{stem}.rou.xml").getroot()
    types = {t.get("id"): t for t in routes.iter("vType")}
    cars = {c.get("id"): c for c in routes.iter("vehicle")}
    assert sorted(cars) == sorted(v.id for v in static)  # and none of the driven cars
    for v in static:
        car = cars[v.id]
        vtype = types[car.get("type")]
        assert [float(vtype.get(k, "nan")) for k in ("length", "width", "height")] == [
            v.length_m,
            v.width_m,
            v.height_m,
        ]
        (stop,) = car
        assert car.get("depart") == "0" and float(stop.get("duration", "0")) >= 1e6
        if v.parking:
            area = areas[stop.get("parkingArea")]
            (space,) = area
            assert area.get("lane") == v.lane_id and float(area.get("endPos", "nan")) == v.pos_m
            x, y, angle = _front(v)
            assert float(space.get("x", "nan")) == pytest.approx(x, abs=1e-9)
            assert float(space.get("y", "nan")) == pytest.approx(y, abs=1e-9)
            assert _angle_diff((180.0 - float(space.get("angle", "nan"))) % 360.0, angle) < 1e-9
        else:
            assert stop.get("lane") == v.lane_id and float(stop.get("endPos", "nan")) == v.pos_m
            assert float(car.get("departPos", "nan")) == v.pos_m
    cfg = ET.parse(exported / f"{stem}.sumocfg").getroot()
    files = cfg.find("input/additional-files")
    assert files is not None and f"{stem}.parking.add.xml" in str(files.get("value")).split(",")
    end = cfg.find("time/end")  # the static vehicles stand for ever: sumo on the .sumocfg ends with the run
    assert (
        end is not None
        and float(run["duration_s"]) < float(end.get("value", "nan")) < float(run["duration_s"]) + 0.1
    )


def test_sumo_shows_every_static_vehicle_at_its_place(
    exported: Path, run: pd.Series, static: tuple[StaticVehicle, ...], tmp_path: Path
) -> None:
    """``sumo`` on the folder's .sumocfg, three steps: from the second step on every parked and
    waiting vehicle's FCD position is its front bumper within 1 mm and its angle its heading's."""
    stem = f"run{int(run['run_id'])}"
    dt = float(
        ET.parse(exported / f"{stem}.sumocfg").getroot().findall("time/step-length")[0].get("value", "")
    )
    fcd = tmp_path / "fcd.xml"
    cmd = [traci_replay.find_binary("sumo"), "-c", str(exported / f"{stem}.sumocfg"), "--end", repr(3 * dt)]
    cmd += ["--fcd-output", str(fcd), "--precision", "6", "--no-step-log", "true"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, check=False)
    assert proc.returncode == 0, proc.stderr
    steps = list(ET.parse(fcd).getroot().iter("timestep"))
    assert len(steps) >= 3
    for step in steps[1:]:
        worst_m, worst_deg = _worst(step, static)
        assert worst_m < 1e-3 and worst_deg < 1e-3, (step.get("time"), worst_m, worst_deg)


def test_a_parked_export_replays_exactly(
    data: Path, exported: Path, run: pd.Series, static: tuple[StaticVehicle, ...], tmp_path: Path
) -> None:
    """``sightline replay``: the driven cars within 1 mm of the recording, SUMO's collision where the run
    had it, and the static vehicles still in place at the last step."""
    out = tmp_path / "o"
    assert main(["replay", str(exported), "--out", str(out)]) == 0
    result = traci_replay.replay(exported)
    assert result.max_fcd_error_m < 1e-3
    assert set(result.front) == {"v0", "v1"}
    hits = [
        float(c.get("time", "nan"))
        for c in ET.parse(out / f"run{int(run['run_id'])}.collisions.xml").getroot()
    ]
    if run["kind"] == "collision":
        assert hits and hits[0] == pytest.approx(float(run["collision_time_s"]), abs=1e-9)
        assert {result.collisions[0][1], result.collisions[0][2]} == {"v0", "v1"}
    else:
        assert hits == [] and result.collisions == []
    last = list(ET.parse(out / f"run{int(run['run_id'])}.fcd.xml").getroot().iter("timestep"))[-1]
    worst_m, worst_deg = _worst(last, static)
    assert worst_m < 1e-3 and worst_deg < 1e-3
    assert float(last.get("time", "0")) >= float(run["duration_s"]) - sumo_step_s(open_recording(data).config)


def test_the_mix_order_does_not_change_the_static_vehicles(data: Path, run: pd.Series) -> None:
    """Regression: meta.json keeps the config with sorted keys, so the sampler must not depend on the
    order the mix is written in (the export re-planned other vehicles than simulate had)."""
    rec = open_recording(data)
    parked = rec.config.scenario.parked
    reversed_mix = dict(reversed(list(parked.mix.items())))
    assert list(reversed_mix) != list(parked.mix)
    other = rec.config.model_copy(
        update={
            "scenario": rec.config.scenario.model_copy(
                update={"parked": parked.model_copy(update={"mix": reversed_mix})}
            )
        }
    )
    seed, run_id = int(run["seed"]), int(run["run_id"])
    scenes = [
        plan_scene(SimContext.create(rec.source, cfg, seed, sensing=False), run_generators(seed, run_id))
        for cfg in (rec.config, other)
    ]
    assert scenes[0].static == scenes[1].static and scenes[0].static


@pytest.mark.parametrize(
    ("column", "change"),
    [("parked_vehicles", 1), ("waiting_vehicles", 1), ("parked_vehicles", -1000)],
    ids=["one parked more", "one waiting more", "parked negative"],
)
def test_export_refuses_counts_the_replan_does_not_match(
    data: Path, run: pd.Series, tmp_path: Path, capsys: pytest.CaptureFixture[str], column: str, change: int
) -> None:
    copy = tmp_path / "d"
    shutil.copytree(data, copy)
    runs = pd.read_parquet(copy / "runs.parquet")
    runs.loc[runs["run_id"] == run["run_id"], column] += change
    runs.to_parquet(copy / "runs.parquet", index=False)
    out = tmp_path / "o"
    argv = ["export-sumo", copy, "--run-id", str(int(run["run_id"])), "--out", out]
    refuses(argv, capsys, victims=(copy,), contains=("runs.parquet", column))
    assert not out.exists()


ROU, PARKING = "rou.xml", "parking.add.xml"

TAMPER_CASES: list[tuple[str, str, str, str, str]] = [
    (
        "stop with a trigger",
        ROU,
        '<stop parkingArea="',
        '<stop triggered="person" parkingArea="',
        "'triggered'",
    ),
    (
        "vehicle with a device param",
        ROU,
        "</vehicle>",
        '<param key="has.fcd.device" value="true"/></vehicle>',
        "<vehicle> is refused with <stop>, <param>",
    ),
    (
        "vehicle with two stops",
        ROU,
        "</vehicle>",
        '<stop lane="C2E_0" endPos="1" duration="1"/></vehicle>',
        "<vehicle> is refused with <stop>, <stop>",
    ),
    ("vehicle departs later", ROU, 'depart="0"', 'depart="5"', "'depart' and 'departSpeed' must be 0"),
    ("vehicle named as a driven one", ROU, 'vehicle id="parked_0"', 'vehicle id="v0"', "a driven vehicle"),
    ("vehicle of an unknown type", ROU, 'type="static_', 'type="nope_', "no vType 'nope_"),
    (
        "unknown parking area",
        ROU,
        'parkingArea="parking_',
        'parkingArea="nope_',
        "is not in the additional files",
    ),
    ("waiting on another lane", ROU, '<stop lane="', '<stop lane="X', "stops on its departure lane"),
    ("waiting past its lane", ROU, 'endPos="', 'endPos="9', "'endPos'"),
    ("area on no lane", PARKING, ' lane="', ' lane="Z9', "is not in the network"),
    (
        "area with roadside spaces",
        PARKING,
        'roadsideCapacity="0"',
        'roadsideCapacity="5"',
        "roadsideCapacity",
    ),
    ("area on the road", PARKING, 'roadsideCapacity="0"', 'roadsideCapacity="0" onRoad="1"', "'onRoad'"),
    ("space not a number", PARKING, '<space x="', '<space x="nan', "'x' must be a finite number"),
    ("area with a param", PARKING, "</parkingArea>", '<param key="k" value="v"/></parkingArea>', "<param>"),
    ("area without its space", PARKING, "<space ", "<notspace ", "<notspace>"),
]


@pytest.mark.parametrize(
    ("which", "old", "new", "expected"), [c[1:] for c in TAMPER_CASES], ids=[c[0] for c in TAMPER_CASES]
)
def test_tampered_parking_or_routes_file_is_one_error(
    exported: Path,
    run: pd.Series,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    which: str,
    old: str,
    new: str,
    expected: str,
) -> None:
    """Refused before SUMO starts, one line naming the file; the folder is left as it was."""
    folder = tmp_path / "x"
    shutil.copytree(exported, folder)
    path = folder / f"run{int(run['run_id'])}.{which}"
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    refuses(["replay", folder], capsys, victims=(folder,), contains=(path.name, expected))
