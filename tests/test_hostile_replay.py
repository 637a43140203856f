"""Received export folders are data (issue 29): ``sightline replay`` and ``sightline export-sumo`` given a
tampered folder, table or output folder refuse it with one ``error:`` line, or do their work, and in
either case change nothing outside their output.

One real run is simulated on the ``straight`` network and exported once per module; each case tampers
a copy. Most refusals happen before SUMO starts; the cases that must show SUMO writing nothing outside
(a ``.sumocfg`` with output keys, links planted in ``--out``) run the replay for real.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pandas as pd
import pytest
import traci

from sightline.cosim import replay_spec, traci_replay
from sightline.studies.cli import main
from tests.hostile import digest, refuses

pytestmark = pytest.mark.sumo

Spec = dict[str, Any]


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One ground-truth run on the straight network."""
    out = tmp_path_factory.mktemp("hostile_replay") / "d"
    assert (
        main(["simulate", "-n", "straight", "--runs", "1", "--seed", "3", "--out", str(out), "--no-sensors"])
        == 0
    )
    return out


@pytest.fixture(scope="module")
def exported(data: Path) -> Path:
    """``export-sumo`` of run 0 (the folder the cases tamper copies of)."""
    folder = data.parent / "x"
    assert main(["export-sumo", str(data), "--run-id", "0", "--out", str(folder)]) == 0
    return folder


@pytest.fixture()
def victim(tmp_path: Path) -> Path:
    """A folder outside every output, with a file the hostile inputs point at."""
    folder = tmp_path / "victim"
    folder.mkdir()
    (folder / "keep.txt").write_text("mine\n")
    return folder


@pytest.fixture()
def folder(exported: Path, tmp_path: Path) -> Path:
    """A fresh copy of the exported folder."""
    copy = tmp_path / "x"
    shutil.copytree(exported, copy)
    return copy


def _edit_spec(folder: Path, change: Callable[[Spec], None]) -> None:
    path = folder / "replay.json"
    spec = json.loads(path.read_text())
    change(spec)
    path.write_text(json.dumps(spec))


def _set(key: str, value: Any) -> Callable[[Spec], None]:
    def change(spec: Spec) -> None:
        spec[key] = value

    return change


def _vehicle(key: str, value: Any, index: int = 0) -> Callable[[Spec], None]:
    def change(spec: Spec) -> None:
        spec["vehicles"][index][key] = value

    return change


def _speeds(make: Callable[[list[float]], list[Any]]) -> Callable[[Spec], None]:
    def change(spec: Spec) -> None:
        spec["vehicles"][0]["speeds_mps"] = make(spec["vehicles"][0]["speeds_mps"])

    return change


def _drop_vehicles(spec: Spec) -> None:
    spec["vehicles"] = []


SPEC_CASES: list[tuple[str, Callable[[Spec], None], str]] = [
    ("unknown route", _vehicle("route_id", "route_nope"), "no route 'route_nope'"),
    ("unknown ego", _set("ego_id", "v9"), "ego_id 'v9'"),
    ("duplicate id", _vehicle("id", "v0", index=1), "duplicate id 'v0'"),
    ("lane not an int", _vehicle("depart_lane", "abc"), "vehicles.0.depart_lane"),
    ("lane past the edge", _vehicle("depart_lane", 9), "depart_lane 9"),
    ("negative lane", _vehicle("depart_lane", -1), "vehicles.0.depart_lane"),
    ("lane as bool", _vehicle("depart_lane", True), "vehicles.0.depart_lane"),
    ("step NaN", _set("step_length_s", math.nan), "step_length_s"),
    ("step zero", _set("step_length_s", 0), "step_length_s"),
    ("step not whole ms", _set("step_length_s", 0.0275), "whole milliseconds"),
    ("speed mode a string", _set("speed_mode", "x"), "speed_mode"),
    ("speed mode past its bits", _set("speed_mode", 1000), "speed_mode"),
    ("lane-change mode negative", _set("lane_change_mode", -1), "lane_change_mode"),
    ("negative speed", _speeds(lambda s: [-1.0, *s[1:]]), "vehicles.0.speeds_mps.0"),
    ("infinite speed", _speeds(lambda s: [math.inf, *s[1:]]), "vehicles.0.speeds_mps.0"),
    ("speed a string", _speeds(lambda s: ["fast", *s[1:]]), "vehicles.0.speeds_mps.0"),
    ("3 million commands", _speeds(lambda s: [0.0] * 3_000_000), "speeds_mps"),
    ("past the longest run", _speeds(lambda s: [0.0] * 30_000), "more speed commands than"),
    ("lists differ", _speeds(lambda s: s[:-1]), "differ in length"),
    ("departure past the lane", _vehicle("depart_pos_m", 1e6), "beyond lane"),
    ("departure NaN", _vehicle("depart_pos_m", math.nan), "vehicles.0.depart_pos_m"),
    ("unknown type", _set("type_id", "truck"), "no vType 'truck'"),
    ("id with a space", _vehicle("id", "v 0;x"), "vehicles.0.id"),
    ("output key", _set("summary_output", "/tmp/s.xml"), "summary_output: unknown key"),
    ("old version", _set("version", 1), "version"),
    ("not a replay file", _set("format", "other"), "format"),
    ("no vehicles", _drop_vehicles, "vehicles"),
    ("negative run id", _set("run_id", -1), "run_id"),
    ("absolute network", _set("net_file", "/etc/hostname"), "net_file"),
    ("network above", _set("net_file", "../victim/keep.txt"), "net_file"),
    ("routes above", _set("route_file", "../x/run0.rou.xml"), "route_file"),
    ("absolute fcd", _set("fcd_file", "/etc/hostname"), "fcd_file"),
    ("additional above", _set("additional_files", ["../victim/keep.txt"]), "additional_files.0"),
    ("missing network", _set("net_file", "gone.net.xml"), "gone.net.xml: not found"),
]


@pytest.mark.parametrize(("change", "expected"), [c[1:] for c in SPEC_CASES], ids=[c[0] for c in SPEC_CASES])
def test_tampered_replay_json_is_one_error(
    folder: Path,
    victim: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    change: Callable[[Spec], None],
    expected: str,
) -> None:
    _edit_spec(folder, change)
    out = tmp_path / "o"
    refuses(["replay", folder, "--out", out], capsys, victims=(folder, victim), contains=(expected,))
    assert not out.exists()


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("{not json", "replay.json"),
        ("[" * 100_000 + "]" * 100_000, "replay.json"),
        ('{"format": "sightline-replay", "version": 2, "run_id": 1e400}', "run_id"),
        ("", "replay.json"),
    ],
    ids=["not json", "nested 100000 deep", "huge number", "empty"],
)
def test_unreadable_replay_json_is_one_error(
    folder: Path, victim: Path, capsys: pytest.CaptureFixture[str], text: str, expected: str
) -> None:
    (folder / "replay.json").write_text(text)
    refuses(["replay", folder], capsys, victims=(folder, victim), contains=(expected,))


def test_missing_replay_json_is_one_error(folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (folder / "replay.json").unlink()
    refuses(["replay", folder], capsys, victims=(folder,), contains=("replay.json: not found",))


def test_replay_json_linked_outside_is_refused(
    folder: Path, victim: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shutil.move(folder / "replay.json", victim / "replay.json")
    (folder / "replay.json").symlink_to(victim / "replay.json")
    refuses(["replay", folder], capsys, victims=(folder, victim), contains=("leads outside",))


def test_file_linked_outside_is_refused(
    folder: Path, victim: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A name inside the folder that is a link to a file outside it."""
    shutil.copy(folder / "run0.rou.xml", victim / "elsewhere.rou.xml")
    (folder / "evil.rou.xml").symlink_to(victim / "elsewhere.rou.xml")
    _edit_spec(folder, _set("route_file", "evil.rou.xml"))
    refuses(["replay", folder], capsys, victims=(folder, victim), contains=("route_file", "leads outside"))


BOMB = (
    '<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
    + "".join(
        f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">' for i in range(1, 10)
    )
    + "]>\n"
)
XXE = '<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>\n'
ROOTS = {"fcd": "fcd-export", "net": "net", "rou": "routes"}


def _xml_file(folder: Path, which: str) -> Path:
    return folder / f"run0.{which}.xml"


XML_CASES: list[tuple[str, str, Callable[[str], str], str]] = [
    ("fcd entity bomb", "fcd", lambda t: BOMB + "<fcd-export>&lol9;</fcd-export>\n", "DOCTYPE"),
    ("fcd external entity", "fcd", lambda t: XXE + "<fcd-export>&xxe;</fcd-export>\n", "DOCTYPE"),
    ("network entity bomb", "net", lambda t: BOMB + "<net>&lol9;</net>\n", "DOCTYPE"),
    ("routes external entity", "rou", lambda t: XXE + "<routes>&xxe;</routes>\n", "DOCTYPE"),
    ("fcd broken", "fcd", lambda t: t[: len(t) // 2], "broken XML"),
    ("fcd x not a number", "fcd", lambda t: t.replace('x="', 'x="abc', 1), "finite time, x and y"),
    ("fcd unknown vehicle", "fcd", lambda t: t.replace('id="v0"', 'id="v7"', 1), "'v7' is not one of"),
    ("network another root", "net", lambda t: "<routes/>", "expected a <net> root"),
    (
        "type with a device param",
        "rou",
        lambda t: t.replace(
            'speedDev="0.0" />',
            'speedDev="0.0"><param key="has.ssm.device" value="true"/>'
            '<param key="device.ssm.file" value="/tmp/ssm.xml"/></vType>',
        ),
        "<vType> with <param> inside is refused",
    ),
    (
        "routes include",
        "rou",
        lambda t: t.replace("</routes>", '<include href="/tmp/a.xml"/></routes>'),
        "<include>",
    ),
    (
        "routes vehicle",
        "rou",
        lambda t: t.replace("</routes>", '<vehicle id="x" route="route_v0" depart="0"/></routes>'),
        "<vehicle> is refused",
    ),
    (
        "route off the network",
        "rou",
        lambda t: t.replace('edges="A2B"', 'edges="Z9"', 1),
        "edge 'Z9' is not in",
    ),
]


@pytest.mark.parametrize(
    ("which", "edit", "expected"), [c[1:] for c in XML_CASES], ids=[c[0] for c in XML_CASES]
)
def test_tampered_xml_is_one_error(
    folder: Path,
    victim: Path,
    capsys: pytest.CaptureFixture[str],
    which: str,
    edit: Callable[[str], str],
    expected: str,
) -> None:
    path = _xml_file(folder, which)
    path.write_text(edit(path.read_text()))
    refuses(["replay", folder], capsys, victims=(folder, victim), contains=(str(path.name), expected))


@pytest.mark.parametrize(
    "element",
    [
        '<inductionLoop id="d" lane="A2B_0" pos="1" period="1" file="{victim}/loop.xml"/>',
        '<edgeData id="e" file="{victim}/edges.xml"/>',
        '<poly id="p" shape="0,0 1,1" type="x"><param key="k" value="v"/></poly>',
    ],
    ids=["detector", "edge data", "poly with children"],
)
def test_additional_file_with_outputs_is_refused(
    folder: Path, victim: Path, capsys: pytest.CaptureFixture[str], element: str
) -> None:
    path = folder / "run0.buildings.poly.xml"
    path.write_text(
        path.read_text().replace("</additional>", element.format(victim=victim) + "</additional>")
    )
    refuses(["replay", folder], capsys, victims=(folder, victim), contains=(path.name, "refused"))


def test_sumo_load_error_is_one_line(
    folder: Path, victim: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """What only SUMO checks (a vehicle type's values) comes back as SUMO's error, on one line; the
    --out folder this call made is removed again (empty), and no private folder is left."""
    path = folder / "run0.rou.xml"
    path.write_text(path.read_text().replace('length="', 'length="-', 1))
    out = tmp_path / "o"
    argv = ["replay", folder, "--out", out]
    refuses(argv, capsys, victims=(folder, victim), contains=("SUMO did not start", "length"))
    assert not out.exists()


SUMOCFG_OUTPUTS = (
    '<output><summary-output value="{victim}/summary.xml"/><tripinfo-output value="../victim/trips.xml"/>'
    '<fcd-output value="{victim}/keep.txt"/><log value="{victim}/log.txt"/></output>'
    '<gui_only><gui-settings-file value="evil.view.xml"/></gui_only></configuration>'
)


def test_sumocfg_outputs_are_never_used(
    folder: Path, victim: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The folder's .sumocfg names outputs outside it (and a snapshot-taking gui file): the replay runs on
    its own command line, so SUMO writes nothing there, and its outputs land in --out only."""
    cfg = folder / "run0.sumocfg"
    text = cfg.read_text()
    cfg.write_text(text[: text.index("<gui_only>")] + SUMOCFG_OUTPUTS.format(victim=victim))
    (folder / "evil.view.xml").write_text(
        f'<viewsettings><snapshot file="{victim}/shot.png" time="0"/></viewsettings>'
    )
    before = digest(victim)
    out = tmp_path / "o"
    assert main(["replay", str(folder), "--out", str(out)]) == 0
    assert "largest distance to the recorded frames: 0.000 mm" in capsys.readouterr().out
    assert digest(victim) == before
    assert sorted(p.name for p in out.iterdir()) == ["run0.collisions.xml", "run0.fcd.xml"]


def test_replay_command_line_takes_nothing_from_the_folder(exported: Path) -> None:
    """Not the folder's .sumocfg (-c) nor its gui-settings file, with or without the GUI."""
    spec = replay_spec.load_replay_spec(exported).as_replay_dict()
    for gui in (False, True):
        cmd = traci_replay._sumo_command(spec, gui, None, "sumo")
        assert "-c" not in cmd and "--configuration-file" not in cmd and "--gui-settings-file" not in cmd
        assert not any(arg.endswith((".sumocfg", ".view.xml")) for arg in cmd)


@pytest.mark.parametrize("name", ["run0.collisions.xml", "run0.fcd.xml"])
def test_replay_replaces_links_planted_in_out(
    folder: Path, victim: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / name).symlink_to(victim / "keep.txt")
    (out / "other.txt").write_text("left alone\n")
    before = digest(victim)
    assert main(["replay", str(folder), "--out", str(out), "--force"]) == 0
    assert digest(victim) == before
    assert (out / name).is_file() and not (out / name).is_symlink()
    assert (out / "other.txt").read_text() == "left alone\n"
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "the private folder stays behind"


def test_replay_refuses_a_folder_in_the_place_of_an_output(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    (out / "run0.fcd.xml").mkdir(parents=True)
    refuses(["replay", folder, "--out", out, "--force"], capsys, victims=(out,), contains=("run0.fcd.xml",))


def test_replay_refuses_an_unknown_track(folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    refuses(["replay", folder, "--track", "v9"], capsys, victims=(folder,), contains=("--track 'v9'",))


def _refusing_add(vid: str, *args: object, **kwargs: object) -> None:
    raise traci.exceptions.TraCIException(f"Invalid route for vehicle '{vid}'.\n(details)")


FAKE_TRACI = SimpleNamespace(exceptions=traci.exceptions, vehicle=SimpleNamespace(add=_refusing_add))
"""Just enough of ``traci`` for :func:`cosim.traci_replay._drive` to meet a TraCI error."""


def test_a_traci_error_names_the_folder_and_vehicle(exported: Path) -> None:
    spec = replay_spec.load_replay_spec(exported).as_replay_dict()
    with pytest.raises(traci_replay.ReplayError) as info:
        traci_replay._drive(FAKE_TRACI, spec, 27, False, None, exported, None)  # type: ignore[arg-type]
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{exported}: vehicle v0: SUMO refused it (Invalid route")


EXPORT_NAMES = ["run0.rou.xml", "replay.json", "run0.net.xml", "run0.fcd.xml", "run0.sumocfg", "replay.py"]


@pytest.mark.parametrize("name", EXPORT_NAMES)
def test_export_force_replaces_links_planted_in_out(
    data: Path, victim: Path, tmp_path: Path, name: str
) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / name).symlink_to(victim / "keep.txt")
    (out / "run0.view.xml").symlink_to(victim / "new.xml")  # a link to a file that does not exist yet
    before = digest(victim)
    assert main(["export-sumo", str(data), "--run-id", "0", "--out", str(out), "--force"]) == 0
    assert digest(victim) == before
    for planted in (name, "run0.view.xml"):
        assert (out / planted).is_file() and not (out / planted).is_symlink()


def test_export_refuses_a_folder_in_the_place_of_a_file(
    data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    (out / "run0.net.xml").mkdir(parents=True)
    argv = ["export-sumo", data, "--run-id", "0", "--out", out, "--force"]
    refuses(argv, capsys, victims=(out, data), contains=("run0.net.xml",))


RUNS_CASES: list[tuple[str, str, Any]] = [
    ("seed negative", "seed", -5),
    ("seed NaN", "seed", math.nan),
    ("seed fractional", "seed", 1.5),
    ("duration NaN", "duration_s", math.nan),
    ("duration inf", "duration_s", math.inf),
    ("duration zero", "duration_s", 0.0),
    ("duration past the longest run", "duration_s", 1e6),
    ("duration a string", "duration_s", "long"),
    ("kind unknown", "kind", "bogus"),
    ("departure NaN", "v0_depart_pos_m", math.nan),
    ("collision time a string", "collision_time_s", "soon"),
    ("collision time negative", "collision_time_s", -1.0),
    ("collision time inf", "collision_time_s", math.inf),
]


@pytest.mark.parametrize(("column", "value"), [c[1:] for c in RUNS_CASES], ids=[c[0] for c in RUNS_CASES])
def test_export_refuses_a_bad_runs_row(
    data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], column: str, value: Any
) -> None:
    """The table reader (types, ranges) or export's own row check (values export needs) refuses it;
    either way the one line names the file and the column."""
    copy = tmp_path / "d"
    shutil.copytree(data, copy)
    runs = pd.read_parquet(copy / "runs.parquet")
    if isinstance(value, str):
        runs[column] = runs[column].astype(object)
    runs[column] = [value] * len(runs)
    runs.to_parquet(copy / "runs.parquet", index=False)
    out = tmp_path / "o"
    refuses(
        ["export-sumo", copy, "--run-id", "0", "--out", out],
        capsys,
        victims=(copy,),
        contains=("runs.parquet", column),
    )
    assert not out.exists()
