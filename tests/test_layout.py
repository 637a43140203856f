"""The layout contract: what the light commands import, shipped studies by name, one config toolkit."""

from __future__ import annotations

import multiprocessing
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest

from sightline.core.config import FrozenModel, apply_overrides, check_key, error_lines, parse_set
from sightline.core.errors import ConfigError, DataError, SightlineError
from sightline.cosim.config import SimulateConfig, load_simulate_config
from sightline.models.config import MODEL_NAMES, TrainConfig, build_config
from sightline.models.errors import DataTableError, TrainConfigError
from sightline.sensors.errors import SensorsError
from sightline.studies.cli import main
from sightline.studies.schema import resolve_study_file, shipped_studies

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "libsumo", "traci", "ray", "matplotlib")


def _imported_by(argv: list[str]) -> set[str]:
    """Top-level packages among HEAVY that ``sightline ARGV`` imports, in a fresh interpreter."""
    code = (
        "import sys\n"
        "from sightline.studies.cli import main\n"
        f"rc = main({argv!r})\n"
        f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))\n"
        "raise SystemExit(rc)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=False)
    assert proc.returncode == 0, proc.stderr
    return set(eval(proc.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("argv", [["--help"], ["study", "validate", "quickstart"], ["study", "list"]])
def test_light_commands_import_neither_torch_nor_libsumo(argv: list[str]) -> None:
    assert _imported_by(argv) == set()


def test_shipped_study_by_name_and_path(capsys: pytest.CaptureFixture[str]) -> None:
    shipped = shipped_studies()
    assert {"quickstart", "paper_replication", "occlusion_sweep"} <= set(shipped)
    assert resolve_study_file("quickstart") == shipped["quickstart"]
    assert resolve_study_file(REPO / "studies" / "quickstart.yaml") == REPO / "studies" / "quickstart.yaml"
    assert main(["study", "validate", "quickstart"]) == 0
    assert main(["study", "validate", "no_such_study"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no_such_study" in err[0] and "quickstart" in err[0]


def test_wheel_ships_studies_and_networks(tmp_path: Path) -> None:
    """A plain (non-editable) install finds the shipped studies and networks by name. The wheel is built
    from a clean copy of the sources: setuptools never empties ``build/``, so a wheel built in the
    checkout would also ship modules that were deleted since the last build."""
    src = tmp_path / "src"
    skip = shutil.ignore_patterns(
        ".git", ".venv", "build", "out", "studies_out", "__pycache__", ".build", "*.egg-info", ".*_cache"
    )
    shutil.copytree(REPO, src, symlinks=True, ignore=skip)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path),
            ".",
        ],
        cwd=src,
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "sightline/studies/quickstart.yaml" in names and "sightline/sumo_nets/cross4/network.yaml" in names
    assert "sightline/py.typed" in names and "sightline/core/errors.py" in names
    assert not any(n.startswith("tests/") or "/.build/" in n for n in names)
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"sightline"}, tops
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    proc = subprocess.run(
        [sys.executable, "-m", "sightline.studies.cli", "study", "validate", "quickstart"],
        cwd=tmp_path,
        env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert (
        str(site)
        in subprocess.run(
            [sys.executable, "-c", "import sightline.studies as s; print(s.__file__)"],
            cwd=tmp_path,
            env={"PYTHONPATH": str(site)},
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    )


def test_model_names_match_the_registry() -> None:
    from sightline.models.nets import REGISTRY

    assert set(REGISTRY) == set(MODEL_NAMES)


def test_one_error_hierarchy() -> None:
    for cls in (ConfigError, DataError, SensorsError, TrainConfigError, DataTableError):
        assert issubclass(cls, SightlineError)
    assert issubclass(TrainConfigError, ConfigError) and issubclass(DataTableError, DataError)


def test_frozen_base_rejects_unknown_keys_and_mutation() -> None:
    class Section(FrozenModel):
        a_m: float = 1.0

    with pytest.raises(Exception, match="Extra inputs"):
        Section.model_validate({"b": 1})
    with pytest.raises(Exception, match="frozen"):
        Section().a_m = 2.0  # type: ignore[misc]


def test_set_parser_is_strict() -> None:
    assert parse_set("a.b=[1, 2]") == (["a", "b"], [1, 2])
    assert parse_set("a=0.3") == (["a"], 0.3)
    for bad in ("a.b", "=1", "a..b=1"):
        with pytest.raises(ConfigError, match=r"expected dotted\.key=value"):
            parse_set(bad)
    with pytest.raises(ConfigError, match=r"--set sim\.max_duration_s: value .* is not valid YAML"):
        parse_set("sim.max_duration_s=[1,")


@pytest.mark.parametrize(
    ("key", "match"),
    [
        ("sim.sensor_rat_hz", r"unknown key 'sim\.sensor_rat_hz'"),
        ("simm.substeps", r"unknown key 'simm'"),
        ("sim.substeps.x", r"'sim\.substeps' takes a value"),
        ("sensors.lidar.fov", r"unknown key 'sensors\.lidar\.fov'"),
    ],
)
def test_unknown_keys_named_for_every_config(key: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        load_simulate_config(None, [f"{key}=1"])
    with pytest.raises(ConfigError, match=match):
        apply_overrides({}, [f"{key}=1"], SimulateConfig)


def test_train_config_uses_the_same_parser() -> None:
    with pytest.raises(TrainConfigError, match=r"unknown key 'model\.hiddn'"):
        build_config(sets=["model.hiddn=3"])
    with pytest.raises(TrainConfigError, match="not valid YAML"):
        build_config(sets=["train.lr=[0.1"])
    assert build_config({"train": {"epochs": 3}}, ["model.hidden=8"]).train.epochs == 3
    check_key(TrainConfig, ["train", "epochs"])


def test_free_form_sections_accept_nested_keys() -> None:
    from sightline.studies.schema import CellConfig

    check_key(CellConfig, ["model", "config", "train", "label_flip"])
    with pytest.raises(ConfigError, match="unknown key"):
        check_key(CellConfig, ["model", "confg"])


def test_error_lines_name_every_field() -> None:
    from pydantic import ValidationError

    try:
        SimulateConfig.model_validate({"sim": {"sensor_rate_hz": -1, "substeps": "x"}})
    except ValidationError as exc:
        lines = error_lines(exc)
    assert lines[0].startswith("sim.sensor_rate_hz: Input should be greater than 0, got -1")
    assert lines[1].startswith("sim.substeps: ")


def _build_after(folder: str, barrier: Any, results: Any) -> None:
    from sightline.cosim.networks import build_network, resolve_network

    src = resolve_network(folder)
    barrier.wait()
    try:
        build_network(src)
        results.put("ok")
    except Exception as exc:
        results.put(repr(exc))


@pytest.mark.sumo
def test_concurrent_builds_of_a_fresh_network(tmp_path: Path) -> None:
    """Regression: workers building the same unbuilt network at once shared one temporary file, so all
    but one failed with ``netconvert failed`` (4 of 4 tries failed before the fix)."""
    net_copy = tmp_path / "c4"
    shutil.copytree(REPO / "sumo_nets" / "cross4", net_copy, ignore=shutil.ignore_patterns(".build"))
    ctx = multiprocessing.get_context("spawn")
    barrier, results = ctx.Barrier(4), ctx.Queue()
    procs = [ctx.Process(target=_build_after, args=(str(net_copy), barrier, results)) for _ in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [results.get(timeout=5) for _ in procs] == ["ok"] * 4
    assert sorted(p.name for p in (net_copy / ".build").iterdir()) == ["build.key", "cross4.net.xml"]
