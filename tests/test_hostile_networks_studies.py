"""Hostile networks, studies and command-line arguments (issue 29, point 7): each is refused with exit
code 2 and one ``error:`` line naming what is wrong, no traceback, before any work, and nothing it
names is changed (:func:`tests.hostile.refuses`).

Networks are copies of the shipped tjunction's sources made hostile in code (``network.yaml`` with
wrong types, unknown keys, names that are paths, netconvert options naming files outside; sources
that are not XML, entity bombs, folders, FIFOs, dangling links; building polygons that are not
numbers; a build folder that is a file; a cached ``.net.xml`` that is not one netconvert wrote),
given to ``simulate -n``, ``nets build`` and ``bench simulate -n``. Studies are one-problem YAML
files given to ``study validate`` (and a few to ``study run``). Before: a source that was a folder or
a dangling link, and a ``.build`` that was a file, ended in a traceback; a FIFO hung the command;
``-t``, ``-n``, ``--reserved-ids`` in ``netconvert_options`` made netconvert read files outside the
folder; ``scale: 1e300`` and ``runs: true`` were taken; ``--runs 10**20`` and a ``--set`` value
nested 5000 deep ended in tracebacks; a cached ``.net.xml`` that was not XML, a traceback."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.hostile import refuses

SOURCES = ("tjunction.nod.xml", "tjunction.edg.xml", "tjunction.poly.xml")

BOMB = (
    '<?xml version="1.0"?><!DOCTYPE b [<!ENTITY a "aaaaaaaaaa">'
    + "".join(f'<!ENTITY {c} "{f"&{p};" * 10}">' for p, c in zip("abcdefgh", "bcdefghi", strict=True))
    + "]><{root}>&i;</{root}>"
)
XXE = '<?xml version="1.0"?><!DOCTYPE x [<!ENTITY x SYSTEM "file:///etc/passwd">]><nodes>&x;</nodes>'
LAUGHS = (
    "a: &a ["
    + ",".join(['"lol"'] * 9)
    + "]\n"
    + "".join(
        f"{k}: &{k} [" + ", ".join([f"*{p}"] * 9) + "]\n" for p, k in zip("abcdefgh", "bcdefghi", strict=True)
    )
)

Mutate = Callable[[Path], object]


def _yaml(text: str) -> Mutate:
    return lambda net: (net / "network.yaml").write_text(text)


def _write(name: str, text: str) -> Mutate:
    return lambda net: (net / name).write_text(text)


def _poly(shape: str) -> Mutate:
    return _write(
        "tjunction.poly.xml", f'<additional><poly id="b" type="building" shape="{shape}"/></additional>'
    )


def _replace(name: str, make: Callable[[Path], object]) -> Mutate:
    """``name`` replaced by what ``make(path)`` puts there (a folder, a link, a FIFO)."""

    def mutate(net: Path) -> None:
        path = net / name
        path.unlink()
        make(path)

    return mutate


def _node_x(value: str) -> Mutate:
    def mutate(net: Path) -> None:
        path = net / "tjunction.nod.xml"
        path.write_text(path.read_text().replace('x="', f'x="{value}', 1))

    return mutate


# (id, how the copy is made hostile, what the error line says)
NETWORKS: list[tuple[str, Mutate, str]] = [
    ("yaml-a-list", _yaml("- a\n- b\n"), "expected a mapping, got list"),
    ("yaml-scale-text", _yaml("scale: big\n"), "scale: Input should be a valid number"),
    ("yaml-scale-negative", _yaml("scale: -1\n"), "scale: Input should be greater than 0"),
    ("yaml-scale-nan", _yaml("scale: .nan\n"), "scale: Input should be a finite number"),
    ("yaml-scale-inf", _yaml("scale: .inf\n"), "scale: Input should be a finite number"),
    ("yaml-scale-huge", _yaml("scale: 1.0e300\n"), "scale: Input should be less than or equal to 1"),
    ("yaml-unknown-key", _yaml("colour: red\n"), "colour: Extra inputs are not permitted"),
    ("yaml-name-dotdot", _yaml("name: ../evil\n"), "name: String should match pattern"),
    ("yaml-name-absolute", _yaml("name: /etc/evil\n"), "name: String should match pattern"),
    ("yaml-name-number", _yaml("name: 5\n"), "name: Input should be a valid string"),
    ("yaml-name-null", _yaml("name: null\n"), "name: Input should be a valid string"),
    (
        "yaml-description-mapping",
        _yaml("description: {a: 1}\n"),
        "description: Input should be a valid string",
    ),
    (
        "yaml-options-text",
        _yaml("netconvert_options: '--foo'\n"),
        "netconvert_options: Input should be a valid",
    ),
    (
        "yaml-options-number",
        _yaml("netconvert_options: [5]\n"),
        "netconvert_options.0: Input should be a valid",
    ),
    (
        "yaml-option-output",
        _yaml("netconvert_options: ['-o', '/tmp/x']\n"),
        "-o: netconvert options that name",
    ),
    ("yaml-option-config", _yaml("netconvert_options: ['-c', '/etc/passwd']\n"), "-c: netconvert options"),
    ("yaml-option-type-file", _yaml("netconvert_options: ['-t', '/etc/passwd']\n"), "-t: netconvert options"),
    (
        "yaml-option-node-files",
        _yaml("netconvert_options: ['--node-files=/etc/passwd']\n"),
        "--node-files: netconvert options",
    ),
    (
        "yaml-option-reserved-ids",
        _yaml("netconvert_options: ['--reserved-ids', '/etc/passwd']\n"),
        "--reserved-ids: netconvert options",
    ),
    (
        "yaml-option-heightmap",
        _yaml("netconvert_options: ['--heightmap.geotiff', '/etc/passwd']\n"),
        "--heightmap.geotiff: netconvert options",
    ),
    ("yaml-billion-laughs", _yaml(LAUGHS), "expands to more than"),
    ("yaml-not-utf8", lambda net: (net / "network.yaml").write_bytes(b"\xff\xfe\x00name"), "not UTF-8"),
    ("yaml-a-folder", _replace("network.yaml", Path.mkdir), "network.yaml is not a regular file"),
    (
        "yaml-links-to-passwd",
        _replace("network.yaml", lambda p: p.symlink_to("/etc/passwd")),
        "expected a mapping",
    ),
    ("nodes-missing", lambda net: (net / "tjunction.nod.xml").unlink(), "needs SUMO sources"),
    ("nodes-not-xml", _write("tjunction.nod.xml", "this is not xml"), "broken XML"),
    ("nodes-binary", lambda net: (net / "tjunction.nod.xml").write_bytes(b"\x00\xff\xfe" * 50), "broken XML"),
    ("nodes-wrong-root", _write("tjunction.nod.xml", "<edges/>"), "expected a <nodes> root element"),
    ("nodes-entity-bomb", _write("tjunction.nod.xml", BOMB.format(root="nodes")), "amplification"),
    ("nodes-external-entity", _write("tjunction.nod.xml", XXE), "undefined entity"),
    ("nodes-a-folder", _replace("tjunction.nod.xml", Path.mkdir), "tjunction.nod.xml: not a regular file"),
    ("nodes-a-fifo", _replace("tjunction.nod.xml", os.mkfifo), "tjunction.nod.xml: not a regular file"),
    (
        "nodes-dangling-link",
        _replace("tjunction.nod.xml", lambda p: p.symlink_to("/nonexistent/x.nod.xml")),
        "tjunction.nod.xml: not a regular file",
    ),
    (
        "nodes-link-to-passwd",
        _replace("tjunction.nod.xml", lambda p: p.symlink_to("/etc/passwd")),
        "tjunction.nod.xml: broken XML",
    ),
    ("edges-wrong-root", _write("tjunction.edg.xml", "<nodes/>"), "expected a <edges> root element"),
    ("edges-a-folder", _replace("tjunction.edg.xml", Path.mkdir), "tjunction.edg.xml: not a regular file"),
    ("polygons-not-xml", _write("tjunction.poly.xml", "<additional><poly"), "broken XML"),
    ("polygons-wrong-root", _write("tjunction.poly.xml", "<nodes/>"), "expected a <additional> root element"),
    ("polygons-entity-bomb", _write("tjunction.poly.xml", BOMB.format(root="additional")), "amplification"),
    (
        "polygons-a-folder",
        _replace("tjunction.poly.xml", Path.mkdir),
        "tjunction.poly.xml: not a regular file",
    ),
    ("polygon-words", _poly("a,b c,d e,f"), "shape must be 'x,y x,y ...'"),
    ("polygon-overflow", _poly("1.1,-5.1 1e400,-5.1 5.1,-1.1"), "coordinates must be finite numbers"),
    (
        "polygon-no-shape",
        _write("tjunction.poly.xml", '<additional><poly id="b"/></additional>'),
        "at least 3",
    ),
    ("build-folder-is-a-file", _write(".build", "x"), ".build: cannot hold the build"),
]


@pytest.mark.parametrize(("mutate", "expected"), [c[1:] for c in NETWORKS], ids=[c[0] for c in NETWORKS])
def test_simulate_refuses_a_hostile_network(
    net_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], mutate: Mutate, expected: str
) -> None:
    mutate(net_copy)
    out = tmp_path / "out"
    argv = ["simulate", "-n", net_copy, "--runs", "1", "--no-sensors", "--out", out]
    refuses(argv, capsys, victims=(net_copy, out), contains=(expected,))


BUILDS = [c for c in NETWORKS if not c[0].startswith("polygon-")]  # a build reads no polygon


@pytest.mark.parametrize(("mutate", "expected"), [c[1:] for c in BUILDS], ids=[c[0] for c in BUILDS])
def test_nets_build_refuses_a_hostile_network(
    net_copy: Path, capsys: pytest.CaptureFixture[str], mutate: Mutate, expected: str
) -> None:
    mutate(net_copy)
    refuses(["nets", "build", net_copy], capsys, victims=(net_copy,), contains=(expected,))


BENCHES = [c for c in NETWORKS if c[0] in ("yaml-option-type-file", "nodes-a-fifo", "polygon-overflow")]


@pytest.mark.parametrize(("mutate", "expected"), [c[1:] for c in BENCHES], ids=[c[0] for c in BENCHES])
def test_bench_refuses_a_hostile_network(
    net_copy: Path, capsys: pytest.CaptureFixture[str], mutate: Mutate, expected: str
) -> None:
    mutate(net_copy)
    argv = ["bench", "simulate", "-n", net_copy, "--runs", "1", "--repeat", "1"]
    refuses(argv, capsys, victims=(net_copy,), contains=(expected,))


NETCONVERT_REFUSES: list[tuple[str, Mutate, str]] = [
    ("node-x-nan", _node_x("nan"), "netconvert failed"),
    ("node-x-huge", _node_x("1e3000"), "netconvert failed"),
    (
        "edge-unknown-nodes",
        _write("tjunction.edg.xml", '<edges><edge id="e" from="no" to="ne"/></edges>'),
        "not known",
    ),
    ("no-edges", _write("tjunction.edg.xml", "<edges/>"), "No edges loaded"),
    ("unknown-option", _yaml("netconvert_options: ['--bogus-option']\n"), "bogus-option"),
]


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("mutate", "expected"), [c[1:] for c in NETCONVERT_REFUSES], ids=[c[0] for c in NETCONVERT_REFUSES]
)
def test_nets_build_refuses_what_netconvert_refuses_and_leaves_the_folder_as_it_was(
    net_copy: Path, capsys: pytest.CaptureFixture[str], mutate: Mutate, expected: str
) -> None:
    """A first build that fails leaves no ``.build`` folder behind."""
    mutate(net_copy)
    refuses(["nets", "build", net_copy], capsys, victims=(net_copy,), contains=("netconvert", expected))


def _cached(text: Callable[[str], str]) -> Mutate:
    """Build the network, then replace its cached ``.net.xml`` (the build key still matching)."""

    def mutate(net: Path) -> None:
        from sightline.cosim.networks import build_network, resolve_network

        path = build_network(resolve_network(net))
        path.write_text(text(path.read_text()))

    return mutate


CACHES: list[tuple[str, Mutate, str]] = [
    ("cache-not-xml", _cached(lambda text: "garbage"), "not a network netconvert wrote"),
    (
        "cache-length-text",
        _cached(lambda text: text.replace('length="', 'length="x', 1)),
        "could not convert",
    ),
    ("cache-no-lanes", _cached(lambda text: "<net/>"), "no drivable lane path"),
]


@pytest.mark.sumo
@pytest.mark.parametrize(("mutate", "expected"), [c[1:] for c in CACHES], ids=[c[0] for c in CACHES])
def test_a_cached_network_that_netconvert_did_not_write_is_refused(
    net_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], mutate: Mutate, expected: str
) -> None:
    mutate(net_copy)
    out = tmp_path / "out"
    argv = ["simulate", "-n", net_copy, "--runs", "1", "--no-sensors", "--out", out]
    refuses(argv, capsys, victims=(net_copy, out), contains=(expected,))


BASE = "name: s\nnetworks: [cross4]\nruns: 4\n"

# (id, study file, what the error line says)
STUDIES: list[tuple[str, str, str]] = [
    ("unknown-key", BASE + "colour: red\n", "colour: unknown key"),
    ("unknown-nested-key", BASE + "sim: {substepz: 2}\n", "sim.substepz: unknown key"),
    (
        "runs-negative",
        "name: s\nnetworks: [cross4]\nruns: -1\n",
        "runs: Input should be greater than or equal to 1",
    ),
    ("runs-nan", "name: s\nnetworks: [cross4]\nruns: .nan\n", "runs: Input should be a finite number"),
    ("runs-inf", "name: s\nnetworks: [cross4]\nruns: .inf\n", "runs: Input should be a finite number"),
    ("runs-text", "name: s\nnetworks: [cross4]\nruns: many\n", "runs: Input should be a valid integer"),
    ("runs-fraction", "name: s\nnetworks: [cross4]\nruns: 1.5\n", "fractional part"),
    ("runs-true", "name: s\nnetworks: [cross4]\nruns: true\n", "runs: expected a number, not true/false"),
    ("runs-list", "name: s\nnetworks: [cross4]\nruns: [1, 2]\n", "runs: Input should be a valid integer"),
    ("seed-negative", BASE + "seed: -1\n", "seed: Input should be greater than or equal to 0"),
    ("seed-past-63-bits", BASE + "seed: 100000000000000000000000\n", "seed: Input should be less than"),
    ("name-dotdot", "name: ../evil\nnetworks: [cross4]\n", "name: String should match pattern"),
    ("name-absolute", "name: /etc/evil\nnetworks: [cross4]\n", "name: String should match pattern"),
    ("name-newline", 'name: "a\\nb"\nnetworks: [cross4]\n', "name: String should match pattern"),
    ("name-missing", "networks: [cross4]\n", "name: Field required"),
    ("networks-empty", "name: s\nnetworks: []\n", "networks: Tuple should have at least 1 item"),
    ("network-unknown", "name: s\nnetworks: [atlantis]\n", "unknown network 'atlantis'"),
    ("network-dotdot", "name: s\nnetworks: ['../../../../../../etc']\n", "needs SUMO sources"),
    ("network-root", "name: s\nnetworks: ['/']\n", "needs SUMO sources"),
    ("network-twice", "name: s\nnetworks: [cross4, cross4]\n", "networks must be distinct"),
    ("networks-text", "name: s\nnetworks: cross4\n", "networks: Input should be a valid tuple"),
    ("network-mapping", "name: s\nnetworks: [{a: 1}]\n", "networks.0: Input should be a valid string"),
    ("network-nul", 'name: s\nnetworks: ["cross4\\0"]\n', "unknown network"),
    ("sweep-unknown-key", BASE + "sweep: {grid: {scenario.nope: [1]}}\n", "unknown key 'scenario.nope'"),
    ("sweep-unknown-section", BASE + "sweep: {grid: {nowhere.at_all: [1]}}\n", "unknown key 'nowhere'"),
    ("sweep-past-range", BASE + "sweep: {grid: {v2v.penetration: [2.0]}}\n", "less than or equal to 1"),
    ("sweep-nan", BASE + "sweep: {grid: {v2v.penetration: [.nan]}}\n", "finite number"),
    ("sweep-no-values", BASE + "sweep: {grid: {v2v.penetration: []}}\n", "needs at least one value"),
    ("sweep-a-scalar", BASE + "sweep: {grid: {v2v.penetration: 0.5}}\n", "Input should be a valid list"),
    ("sweep-grid-a-list", BASE + "sweep: {grid: [1, 2]}\n", "sweep.grid: Input should be a valid dictionary"),
    (
        "sweep-zip-lengths",
        BASE + "sweep: {zip: {v2v.penetration: [0, 1], sim.substeps: [1, 2, 3]}}\n",
        "zip lists must have one length",
    ),
    ("sweep-of-runs", BASE + "sweep: {grid: {runs: [1, 2]}}\n", "sweep.grid.runs: unknown key"),
    ("sweep-substeps-zero", BASE + "sweep: {grid: {sim.substeps: [0]}}\n", "greater than or equal to 1"),
    ("sweep-misspelt", BASE + "sweep: {grids: {v2v.penetration: [0]}}\n", "did you mean 'sweep.grid'"),
    (
        "substeps-past-range",
        BASE + "sim: {substeps: 1000}\n",
        "sim.substeps: Input should be less than or equal",
    ),
    (
        "duration-huge",
        BASE + "sim: {max_duration_s: 1.0e9}\n",
        "sim.max_duration_s: Input should be less than",
    ),
    ("share-past-one", BASE + "scenario: {collision_share: 1.5}\n", "scenario.collision_share"),
    ("length-negative", BASE + "scenario: {vehicle: {length_m: -1}}\n", "scenario.vehicle.length_m"),
    ("length-inf", BASE + "scenario: {vehicle: {length_m: .inf}}\n", "finite number"),
    ("std-negative", BASE + "scenario: {v_max_mps: {mean: 3, std: -1, low: 1, high: 7}}\n", "v_max_mps.std"),
    ("uniform-inverted", BASE + "scenario: {v_init_fraction: {low: 0.9, high: 0.1}}\n", "need low <= high"),
    ("encounter-unknown", BASE + "scenario: {encounters: [teleport]}\n", "scenario.encounters.0"),
    ("camera-rig-unknown", BASE + "sensors: {cameras: hubble}\n", "unknown camera rig 'hubble'"),
    ("workers-zero", BASE + "execution: {workers: 0}\n", "execution.workers"),
    ("executor-unknown", BASE + "execution: {executor: evil}\n", "unknown executor 'evil'"),
    ("limits-zero", BASE + "limits: {max_cells: 0}\n", "limits.max_cells"),
    ("top-a-list", "- a\n- b\n", "expected a mapping of study fields, got list"),
    ("top-null", "null\n", "expected a mapping of study fields"),
    ("section-a-list", BASE + "sim: [1, 2]\n", "sim: Input should be a valid dictionary"),
]


@pytest.mark.parametrize(("text", "expected"), [c[1:] for c in STUDIES], ids=[c[0] for c in STUDIES])
def test_study_validate_refuses_a_hostile_study(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expected: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    refuses(["study", "validate", path], capsys, victims=(tmp_path,), contains=(str(path), expected))


def test_a_study_naming_a_hostile_network_folder_is_refused(
    net_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (net_copy / "network.yaml").write_text("netconvert_options: ['-n', '/etc/passwd']\n")
    path = tmp_path / "s.yaml"
    path.write_text(f"name: s\nnetworks: ['{net_copy}']\nruns: 4\n")
    out = tmp_path / "study"
    refuses(
        ["study", "run", path, "--out", out],
        capsys,
        victims=(net_copy, path, out),
        contains=("-n: netconvert",),
    )


@pytest.mark.parametrize(
    ("text", "expected"),
    [c[1:] for c in STUDIES if c[0] in ("runs-true", "network-dotdot", "sweep-nan")],
    ids=["runs-true", "network-dotdot", "sweep-nan"],
)
def test_study_run_refuses_before_making_its_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expected: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    out = tmp_path / "study"
    refuses(["study", "run", path, "--out", out], capsys, victims=(path, out), contains=(expected,))


SIMULATE = ["simulate", "-n", "cross4", "--runs", "1", "--no-sensors"]

# (id, arguments ({out}: the output folder), what the error line says)
ARGUMENTS: list[tuple[str, list[str], str]] = [
    (
        "workers-zero",
        [*SIMULATE, "--workers", "0"],
        "'--workers': Input should be greater than or equal to 1",
    ),
    ("workers-negative", [*SIMULATE, "--workers", "-1"], "'--workers'"),
    ("workers-text", [*SIMULATE, "--workers", "two"], "'--workers': Input should be a valid integer"),
    ("runs-negative", ["simulate", "-n", "cross4", "--runs", "-1"], "'--runs': Input should be greater than"),
    (
        "runs-fraction",
        ["simulate", "-n", "cross4", "--runs", "1.5"],
        "'--runs': Input should be a valid integer",
    ),
    (
        "runs-past-int64",
        ["simulate", "-n", "cross4", "--runs", str(10**20)],
        "'--runs': Input should be less than",
    ),
    ("seed-text", [*SIMULATE, "--seed", "x"], "'--seed': Input should be a valid integer"),
    ("seed-negative", [*SIMULATE, "--seed", "-1"], "'--seed': Input should be greater than or equal to 0"),
    ("seed-past-63-bits", [*SIMULATE, "--seed", str(2**64)], "'--seed': Input should be less than"),
    ("set-no-equals", [*SIMULATE, "--set", "junk"], "--set 'junk': expected dotted.key=value"),
    ("set-no-key", [*SIMULATE, "--set", "=1"], "expected dotted.key=value"),
    ("set-empty-part", [*SIMULATE, "--set", "sim..substeps=1"], "expected dotted.key=value"),
    ("set-unknown-key", [*SIMULATE, "--set", "sim.nope=1"], "unknown key 'sim.nope'"),
    ("set-unknown-section", [*SIMULATE, "--set", "nowhere.x=1"], "unknown key 'nowhere'"),
    (
        "set-wrong-type",
        [*SIMULATE, "--set", "sim.substeps=abc"],
        "sim.substeps: Input should be a valid integer",
    ),
    ("set-true-for-a-number", [*SIMULATE, "--set", "sim.substeps=true"], "expected a number, not true/false"),
    ("set-nan", [*SIMULATE, "--set", "sim.sensor_rate_hz=.nan"], "finite number"),
    ("set-overflow", [*SIMULATE, "--set", "sim.max_duration_s=1e400"], "finite number"),
    ("set-broken-yaml", [*SIMULATE, "--set", "sim.substeps=[1"], "is not valid YAML"),
    (
        "set-nested-5000-deep",
        [*SIMULATE, "--set", "sim.substeps=" + "[" * 5000 + "]" * 5000],
        "nested deeper",
    ),
    ("set-key-below-a-value", [*SIMULATE, "--set", "sim.substeps.x=1"], "takes a value, not keys"),
    ("set-section-a-number", [*SIMULATE, "--set", "sim=1"], "sim: Input should be a valid dictionary"),
    ("network-unknown", ["simulate", "-n", "atlantis"], "unknown network 'atlantis'"),
    ("network-a-file", ["simulate", "-n", "/etc/passwd"], "unknown network '/etc/passwd'"),
    ("network-dotdot", ["simulate", "-n", "../../../../../../etc"], "needs SUMO sources"),
    ("bench-runs-zero", ["bench", "simulate", "--runs", "0"], "'--runs': Input should be greater than"),
    ("bench-repeat-zero", ["bench", "sensors", "--repeat", "0"], "'--repeat'"),
    ("bench-set-junk", ["bench", "simulate", "--set", "junk"], "expected dotted.key=value"),
    ("nets-build-unknown", ["nets", "build", "atlantis"], "unknown network 'atlantis'"),
    ("study-run-workers-zero", ["study", "run", "quickstart", "--workers", "0"], "'--workers'"),
    ("study-run-executor", ["study", "run", "quickstart", "--executor", "evil"], "unknown executor"),
]


@pytest.mark.parametrize(("argv", "expected"), [c[1:] for c in ARGUMENTS], ids=[c[0] for c in ARGUMENTS])
def test_hostile_arguments_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], expected: str
) -> None:
    out = tmp_path / "out"
    with_out = [*argv, "--out", out] if argv[0] in ("simulate", "study") else argv
    refuses(with_out, capsys, victims=(out,), contains=(expected,))


def test_config_files_that_are_not_files_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A ``--config`` that is a folder or a FIFO (read, it would block for ever) is refused by name."""
    fifo = tmp_path / "c.fifo"
    os.mkfifo(fifo)
    out = tmp_path / "out"
    for config in (tmp_path, fifo):
        refuses(
            [*SIMULATE, "--config", config, "--out", out],
            capsys,
            victims=(out,),
            contains=(f"{config}: config file is not a regular file",),
        )
