"""A study a newcomer can write from the docs: the reference generated from the schema (and kept equal to
docs/study-reference.md), `study init`, did-you-mean for unknown keys, the hint that sweeps go under
sweep.grid, and the obvious first study validating without extra keys."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from sightline.core.config import apply_overrides, validate
from sightline.core.errors import ConfigError
from sightline.cosim.config import SimulateConfig
from sightline.models.config import TrainConfig
from sightline.studies.api import Study
from sightline.studies.cli import main
from sightline.studies.outputs import STUDY_OUTPUTS, describe_output, output_matches
from sightline.studies.reference import FIRST_STUDY, reference_markdown, study_rows, unit_of
from sightline.studies.runner import plan_datasets
from sightline.studies.schema import DEFAULT_TRAIN_PENETRATION, CellConfig, StudySpec, study_problems
from sightline.studies.storage import StudyDir

REPO = Path(__file__).resolve().parents[1]
REFERENCE = REPO / "docs" / "study-reference.md"
BASE = "name: t\nnetworks: [cross4]\nruns: 4\n"


def test_committed_reference_is_the_generated_one(capsys: pytest.CaptureFixture[str]) -> None:
    """docs/study-reference.md cannot drift from the schema: regenerate it with
    `sightline study reference > docs/study-reference.md`."""
    assert main(["study", "reference"]) == 0
    printed = capsys.readouterr().out
    assert printed == reference_markdown()
    assert REFERENCE.read_text(encoding="utf-8") == printed, "run: sightline study reference > " + str(
        REFERENCE.relative_to(REPO)
    )
    assert "docs/study-reference.md" in (REPO / "README.md").read_text()


def test_every_key_has_a_row_and_a_description() -> None:
    groups = study_rows()
    rows = [r for rows in groups.values() for r in rows]
    keys = {r.key for r in rows}
    for name in StudySpec.model_fields:
        assert name in keys or name in groups, name
    for section in ("sim", "scenario", "conflicts", "occlusion", "sensors", "v2v", "model"):
        fields = CellConfig.model_fields[section].annotation.model_fields  # type: ignore[union-attr]
        assert {f"{section}.{f}" for f in fields} <= keys, section
    assert {f"model.config.{s}" for s in TrainConfig.model_fields} <= keys
    assert "model.config.model.name" not in keys  # a study sets the kind in model.kinds
    missing = [r.key for r in rows if not r.description]
    assert not missing, f"add a description (attribute docstring) to {missing}"
    assert len(keys) == len(rows), "each key once"


def _value_at(tree: Any, key: str) -> Any:
    for part in key.split("."):
        tree = tree[part]
    return tree


def _sweep_one(key: str, value: Any) -> list[str]:
    data = {"name": "t", "networks": ["cross4"], "runs": 4, "sweep": {"grid": {key: [value]}}}
    return study_problems(data)[1]


def test_the_sweep_column_is_what_the_sweep_validation_accepts() -> None:
    """Every key marked sweepable can be swept (at its default value), and every key marked not
    sweepable is refused under sweep.grid."""
    cell, train = CellConfig().model_dump(mode="json"), TrainConfig().model_dump(mode="json")
    rows = [r for rows in study_rows().values() for r in rows if r.type != "section"]
    yes = [r for r in rows if r.sweep == "yes"]
    no = [r for r in rows if r.sweep == "no"]
    assert len(yes) > 100 and {"name", "runs", "evaluation.twins", "sensors.cameras[].fx_px"} <= {
        r.key for r in no
    }
    for row in yes:
        nested = row.key.startswith("model.config.")
        value = (
            _value_at(train, row.key.removeprefix("model.config.")) if nested else _value_at(cell, row.key)
        )
        assert _sweep_one(row.key, value) == [], row.key
    for row in no:
        problems = _sweep_one(row.key.replace("[]", ".0"), 1)
        assert problems and row.key.split(".")[0].split("[")[0] in problems[0], (row.key, problems)


def test_units_come_from_the_key_names() -> None:
    assert [
        unit_of(n) for n in ("max_range_m", "a_mu_mps2", "v_init_mps", "tx_power_dbm", "per_wall_db")
    ] == [
        "m",
        "m/s²",
        "m/s",
        "dBm",
        "dB",
    ]
    assert unit_of("penetration") == "" and unit_of("rate_hz") == "Hz" and unit_of("fixed_s") == "s"
    rows = {r.key: r for rows in study_rows().values() for r in rows}
    assert rows["scenario.v_max_mps"].unit == "m/s" and rows["v2v.penetration"].allowed == "≥ 0, ≤ 1"
    assert rows["occlusion.buildings"].allowed == "network \\| generated"
    assert rows["sensors.cameras"].default == "qcar_csi_front"


def test_study_outputs_cover_the_study_folder_paths() -> None:
    """Each path :class:`StudyDir` builds has a row of :data:`STUDY_OUTPUTS`, and the model folder's
    rows are exactly what :mod:`models.artifact` writes (the run-level check is in test_study_run)."""
    from sightline.models.artifact import CV_FILES, FILES

    store = StudyDir(Path("out"))
    cell, train = "c001_cross4_penetration-0.5", "train_cross4"
    paths = [
        store.manifest_path,
        *store.chunk_paths(cell, "main", 3),
        *store.chunk_paths(cell, "ego_only", 0),
        *store.chunk_paths(train, "main", 0),
        store.dataset_dir(cell) / "cell.json",
        store.variant_dir(cell, "reference") / "runs.parquet",
        store.variant_dir(cell, "reference") / "per_run_lstm.parquet",
        store.variant_dir(train, "main") / "meta.json",
    ]
    for path in paths:
        relative = path.relative_to(store.root).as_posix()
        assert describe_output(relative), relative
    assert describe_output("cells/c001/frames.parquet/x") is None  # `*` never crosses a `/`
    assert not output_matches("cells/*/runs.parquet", "cells/a/b/runs.parquet")
    model_rows = {p.removeprefix("models/*/") for p, _ in STUDY_OUTPUTS if p.startswith("models/*/")}
    assert model_rows == set(FILES) | set(CV_FILES)
    assert len({p for p, _ in STUDY_OUTPUTS}) == len(STUDY_OUTPUTS)


def test_the_obvious_first_study_validates_without_extra_keys(tmp_path: Path) -> None:
    """Regression: the default training penetration of 1 made the study validation refuse a sweep of
    v2v.penetration down to 0; the per-network training set now defaults to a mix."""
    path = tmp_path / "first.yaml"
    path.write_text(FIRST_STUDY)
    study = Study.load(path)
    assert [c.config.v2v.penetration for c in study.cells] == [0.0, 0.5, 1.0]
    assert study.runs == 100 and study.base.model.retrain == "per_network"
    assert study.base.training_config().v2v.penetration == DEFAULT_TRAIN_PENETRATION
    datasets, train_of = plan_datasets(study, list(study.cells))  # what the runner would simulate
    (train,) = [d for d in datasets if d.id == "train_cross4"]
    assert train.configs["main"].v2v.penetration == DEFAULT_TRAIN_PENETRATION
    assert set(train_of.values()) == {"train_cross4"} and len(train.run_ids) == 100
    assert main(["study", "validate", str(path)]) == 0


@pytest.mark.parametrize(
    ("extra", "train_pen"),
    [
        ("", 1.0),  # nothing scores ego-only tracks: the training set keeps the study's penetration
        ("evaluation: {twins: true}\n", DEFAULT_TRAIN_PENETRATION),
        ("model: {train_set: {v2v.penetration: 0.3}}\nevaluation: {twins: true}\n", 0.3),
        ("v2v: {penetration: 0.5}\nevaluation: {twins: true}\n", 0.5),
    ],
)
def test_the_training_mix_is_a_default_only_where_needed(
    tmp_path: Path, extra: str, train_pen: float
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(BASE + extra)
    assert Study.load(path).base.training_config().v2v.penetration == train_pen


def test_study_init_writes_a_study_that_validates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "my_study.yaml"
    assert main(["study", "init", str(path), "--network", "tjunction"]) == 0
    text = path.read_text()
    assert text.startswith("#") and "docs/study-reference.md" in text
    study = Study.load(path)
    assert study.name == "my_study" and study.networks == ("tjunction",)
    assert [c.values for c in study.cells] == [{"v2v.penetration": v} for v in (0, 0.5, 1)]
    assert main(["study", "validate", str(path)]) == 0
    capsys.readouterr()
    path.write_text("# mine\n")
    assert main(["study", "init", str(path)]) == 2  # nothing already written is replaced
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already exists" in err[0] and "--force" in err[0]
    assert path.read_text() == "# mine\n"
    assert main(["study", "init", str(path), "--force"]) == 0
    assert Study.load(path).networks == ("cross4",)


@pytest.mark.parametrize(
    ("args", "text"),
    [(["--network", "atlantis"], "--network: unknown network 'atlantis'"), ([], "is a folder")],
)
def test_study_init_refuses_bad_input_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], text: str
) -> None:
    target = tmp_path / ("s.yaml" if args else "")
    assert main(["study", "init", str(target), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


UNKNOWN_KEYS = [
    ("evaluaton: {twins: true}\n", "evaluaton: unknown key; did you mean 'evaluation'?"),
    ("v2v: {penetraton: 0.5}\n", "v2v.penetraton: unknown key; did you mean 'v2v.penetration'?"),
    ("sensors: {lidar: {max_rnge_m: 3}}\n", "did you mean 'sensors.lidar.max_range_m'?"),
    (
        "sensors: {cameras: [{fx_pz: 3}]}\n",
        "sensors.cameras.0.fx_pz: unknown key; did you mean 'sensors.cameras.0.fx_px'",
    ),
    ("model: {kind: [lstm]}\n", "model.kind: unknown key; did you mean 'model.kinds'?"),
    ("model: {config: {train: {epoch: 3}}}\n", "did you mean 'train.epochs'?"),
    (
        "model: {train_set: {v2v.penetraton: 0.5}}\n",
        "unknown key 'v2v.penetraton'; did you mean 'v2v.penetration'",
    ),
    (
        "sweep: {grid: {v2v.penetraton: [0, 1]}}\n",
        "sweep.grid.v2v.penetraton: unknown key 'v2v.penetraton'; did",
    ),
    ("execution: {worker: 3}\n", "execution.worker: unknown key; did you mean 'execution.workers'?"),
    (
        "conflicts: {near_miss_tc_s: 1}\n",
        "did you mean 'conflicts.near_miss_ttc_s' or 'conflicts.near_miss_pet_s'?",
    ),
    ("colour: red\n", "colour: unknown key; valid here: name, description, seed"),
]
SWEEPS_MISPLACED = [
    (
        "v2v: {penetration: [0, 0.5, 1]}\n",
        "v2v.penetration: ",
        "sweep: {grid: {v2v.penetration: [0, 0.5, 1]}}",
    ),
    (
        "v2v.penetration: [0, 0.5, 1]\n",
        "v2v.penetration: unknown key here",
        "sweep: {grid: {v2v.penetration: [0, 0.5, 1]}}",
    ),
    ("v2v.penetration: 0.5\n", "v2v.penetration: unknown key here", "v2v: {penetration: 0.5}"),
    ("sweep: {v2v.penetration: [0, 1]}\n", "sweep.v2v.penetration: unknown key here", "under sweep.grid"),
    (
        "sweep: {grid: {v2v: {penetration: [0, 1]}}}\n",
        "sweep.grid.v2v: ",
        "sweep: {grid: {v2v.penetration: [0, 1]}}",
    ),
    (
        "scenario: {sigma_a_mps2: [0.1, 0.2]}\n",
        "scenario.sigma_a_mps2: ",
        "sweep: {grid: {scenario.sigma_a_mps2:",
    ),
]


@pytest.mark.parametrize(("extra", "want"), UNKNOWN_KEYS, ids=[u[1].split(":")[0] for u in UNKNOWN_KEYS])
def test_an_unknown_key_names_the_closest_valid_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: str, want: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(BASE + extra)
    assert main(["study", "validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {path}: ") and want in err[0], err


@pytest.mark.parametrize(
    ("extra", "where", "hint"), SWEEPS_MISPLACED, ids=[s[1].split(":")[0] for s in SWEEPS_MISPLACED]
)
def test_a_sweep_in_the_wrong_place_says_where_sweeps_go(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: str, where: str, hint: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(BASE + extra)
    assert main(["study", "validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: {where}" in err[0] and hint in err[0], err
    out = tmp_path / "out"
    assert main(["study", "run", str(path), "--out", str(out)]) == 2  # the same line stops a run
    assert hint in capsys.readouterr().err and not out.exists()


def test_a_list_valued_key_gets_no_sweep_hint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(BASE + "scenario: {encounters: []}\n")
    assert main(["study", "validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "scenario.encounters" in err and "sweep" not in err


def test_a_sub_key_of_a_distribution_can_be_swept() -> None:
    """Regression: sweeping scenario.v_max_mps.mean was refused (std, low and high 'Field required');
    a sweep now keeps a distribution's other keys at their defaults, as --set does."""
    study = Study(
        name="t", networks=("cross4",), runs=4, sweep={"grid": {"scenario.v_max_mps.mean": [3.0, 4.0]}}
    )
    dists = [c.config.scenario.v_max_mps for c in study.cells]
    default = SimulateConfig().scenario.v_max_mps
    assert [d.mean for d in dists] == [3.0, 4.0]
    assert all((d.std, d.low, d.high) == (default.std, default.low, default.high) for d in dists)


def test_a_study_sets_the_conflict_thresholds() -> None:
    """Regression: `conflicts` (the near-miss thresholds) was a simulate section a study could sweep but
    not set."""
    study = Study(name="t", networks=("cross4",), runs=4, conflicts={"near_miss_ttc_s": 1.0})
    assert study.cells[0].config.conflicts.near_miss_ttc_s == 1.0


def test_configs_outside_studies_name_the_closest_key_too() -> None:
    with pytest.raises(
        ConfigError, match=r"unknown key 'sim\.sensor_rat_hz'; did you mean 'sim\.sensor_rate_hz'\?"
    ):
        apply_overrides({}, ["sim.sensor_rat_hz=1"], SimulateConfig)
    with pytest.raises(
        ConfigError, match=r"^cfg: sim\.substep: unknown key; did you mean 'sim\.substeps'\?$"
    ):
        validate(SimulateConfig, {"sim": {"substep": 3}}, "cfg")
