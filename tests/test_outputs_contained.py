"""Outputs that cannot hurt: names are names, derived paths stay in their roots, nothing existing is
replaced unless asked, and the checks come before any work (each case: exit 2, one ``error:`` line,
prior files untouched)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sightline.core.outputs import OutputError, check_name, contained
from sightline.studies.cli import main
from sightline.studies.schema import network_key


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("error: ") and "Traceback" not in err[0]
    return err[0]


def _set_meta(folder: Path, **changes: object) -> None:
    path = folder / "network.yaml"
    meta = yaml.safe_load(path.read_text()) if path.exists() else {}
    meta.update(changes)
    path.write_text(yaml.safe_dump(meta))


@pytest.mark.parametrize("name", ["/../../x", "a/b", "..", ".", "", "-x"])
def test_names_are_not_paths(name: str) -> None:
    with pytest.raises(OutputError, match="not a path"):
        check_name(name, "name")
    assert check_name("cross4.v2", "name") == "cross4.v2"


def test_contained_refuses_escapes(tmp_path: Path) -> None:
    assert contained(tmp_path, "cells", "c000") == (tmp_path / "cells" / "c000").resolve()
    for parts in (("..", "x"), ("/etc",), ("cells", "../../x")):
        with pytest.raises(OutputError, match="leads outside"):
            contained(tmp_path, *parts)


def test_network_key_of_a_path_is_a_name() -> None:
    assert network_key("cross4") == "cross4"
    keys = {network_key(p) for p in ("/a/net/x", "/b/net/x", "../../x")}
    assert len(keys) == 3
    assert all("/" not in k and check_name(k, "k") for k in keys)


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"name": "/../../../../tmp/escape"}, "name"),
        ({"netconvert_options": ["--plain-output-prefix", "/tmp/escape"]}, "--plain-output-prefix"),
        ({"netconvert_options": ["--save-configuration", "/tmp/escape.cfg"]}, "--save-configuration"),
        ({"netconvert_options": ["-c", "/tmp/other.netccfg"]}, "-c"),
    ],
)
def test_network_yaml_cannot_write_outside_its_build_folder(
    net_copy: Path, capsys: pytest.CaptureFixture[str], changes: dict[str, object], expected: str
) -> None:
    _set_meta(net_copy, **changes)
    assert main(["nets", "build", str(net_copy)]) == 2
    assert expected in _one_error_line(capsys)
    assert not (net_copy / ".build").exists()


def test_study_named_dotdot_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    study = tmp_path / "s.yaml"
    study.write_text("name: ..\nnetworks: [cross4]\nruns: 2\n")
    assert main(["study", "validate", str(study)]) == 2
    assert "name" in _one_error_line(capsys)


@pytest.mark.sumo
def test_simulate_refuses_existing_outputs_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "d"
    argv = ["simulate", "-n", "cross4", "--runs", "1", "--no-sensors", "--out", str(out)]
    assert main(argv) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(argv) == 2
    assert "--force" in _one_error_line(capsys)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert main([*argv, "--force"]) == 0
    a_file = tmp_path / "file"
    a_file.write_text("mine")
    assert main([*argv[:-1], str(a_file)]) == 2
    assert "not a folder" in _one_error_line(capsys)
    assert a_file.read_text() == "mine"
    assert main([*argv[:-1], str(tmp_path / "new"), "--seed", str(2**64)]) == 2
    _one_error_line(capsys)
    assert not (tmp_path / "new").exists()


@pytest.mark.sumo
def test_train_and_score_refuse_existing_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "m"
    model.mkdir()
    (model / "mine.txt").write_text("mine")
    # the check comes before the data folder is read: no data needed to see it
    assert main(["train", "--data", str(tmp_path / "none"), "--out", str(model)]) == 2
    assert "--force" in _one_error_line(capsys)
    scores = tmp_path / "scores.parquet"
    scores.write_text("mine")
    argv = ["score", "--model", str(model), "--data", str(tmp_path / "none"), "--out", str(scores)]
    assert main(argv) == 2
    assert "--force" in _one_error_line(capsys)
    assert scores.read_text() == "mine" and (model / "mine.txt").read_text() == "mine"


def test_outputs_get_the_users_umask(tmp_path: Path) -> None:
    import os

    import pandas as pd

    from sightline.core import outputs
    from sightline.core.writing import atomic_write_bytes
    from sightline.cosim.storage import write_parquet

    old = os.umask(0o022)
    outputs._umask.cache_clear()
    try:
        write_parquet(pd.DataFrame({"a": [1]}), tmp_path / "t.parquet")
        atomic_write_bytes(tmp_path / "m.json", b"{}")
    finally:
        os.umask(old)
        outputs._umask.cache_clear()
    assert (tmp_path / "t.parquet").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "m.json").stat().st_mode & 0o777 == 0o644


def test_render_and_evaluate_refuse_existing_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    png, js = tmp_path / "r.png", tmp_path / "e.json"
    png.write_text("mine")
    js.write_text("mine")
    assert main(["render", str(tmp_path / "none"), "--run-id", "0", "--out", str(png)]) == 2
    assert "--force" in _one_error_line(capsys)
    argv = ["evaluate", "--model", str(tmp_path / "m"), "--data", str(tmp_path / "d"), "--json", str(js)]
    assert main(argv) == 2
    assert "--json" in _one_error_line(capsys)
    assert png.read_text() == "mine" and js.read_text() == "mine"
