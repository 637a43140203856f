"""The value sets the tables and configs use are StrEnums defined once (``core.tables``,
``models.config``, ``studies.schema``); the tuples readers use hold their plain values; an unknown
value is a one-line error listing the valid ones; and the report reads a model folder's kind and
variant from the folder's own files, not from its name (no torch, no SUMO)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from sightline.core.errors import SightlineError
from sightline.core.tables import (
    CAM_STATUSES,
    ENCOUNTER_KINDS,
    LIDAR_STATUSES,
    MODES,
    RUN_KINDS,
    CamStatus,
    EncounterKind,
    LidarStatus,
    Mode,
    RunKind,
)
from sightline.cosim.config import SimulateConfig, load_simulate_config
from sightline.models.config import MODEL_NAMES, ModelKind, build_config
from sightline.studies import report
from sightline.studies.schema import MODEL_VARIANTS, ModelVariant, Twin, model_variant_of

# ---------------------------------------------------------------- one definition each

DOCUMENTED = [
    # (enum, the tuple readers use, the values ARCHITECTURE.md / core.tables document, in order)
    (RunKind, RUN_KINDS, ("safe", "near_miss", "collision")),
    (EncounterKind, ENCOUNTER_KINDS, ("crossing", "merging", "following")),
    (Mode, MODES, ("ego", "coop", "none")),
    (
        CamStatus,
        CAM_STATUSES,
        (
            "detected",
            "out_of_range",
            "out_of_fov",
            "occluded_building",
            "occluded_vehicle",
            "too_small",
            "missed",
        ),
    ),
    (
        LidarStatus,
        LIDAR_STATUSES,
        ("detected", "out_of_range", "occluded_building", "occluded_vehicle", "too_few_points"),
    ),
    (ModelKind, MODEL_NAMES, ("gru", "lstm", "tcn", "ttc")),
]


@pytest.mark.parametrize(
    ("enum", "values", "documented"), DOCUMENTED, ids=lambda x: getattr(x, "__name__", "")
)
def test_enum_values_are_the_documented_tuple(enum: type, values: tuple[str, ...], documented: tuple) -> None:
    assert tuple(m.value for m in enum) == documented
    assert values == documented
    # the tuples hold plain strings: what a writer copies out of them is a str and nothing else
    assert all(type(v) is str for v in values)
    # and members are those strings (a table value compares, hashes and formats as its member)
    for member, value in zip(enum, documented, strict=True):
        assert (
            member == value and hash(member) == hash(value) and f"{member}" == value and str(member) == value
        )


def test_study_vocabularies() -> None:
    assert tuple(Twin) == ("main", "reference", "ego_only")
    assert tuple(ModelVariant) == ("perceived", "oracle", "intent")
    assert tuple(MODEL_VARIANTS) == tuple(ModelVariant)


def test_encounters_default_is_every_kind_and_dumps_plain_strings() -> None:
    cfg = SimulateConfig()
    assert cfg.scenario.encounters == ENCOUNTER_KINDS
    dumped = cfg.model_dump(mode="json")["scenario"]["encounters"]
    assert dumped == list(ENCOUNTER_KINDS) and all(type(v) is str for v in dumped)
    picked = load_simulate_config(sets=["scenario.encounters=[merging]"]).scenario.encounters
    assert picked == (EncounterKind.MERGING,)


# ---------------------------------------------------------------- unknown values: one line, valid ones listed


def test_unknown_encounter_kind_is_one_line_listing_the_valid_ones() -> None:
    with pytest.raises(SightlineError) as err:
        load_simulate_config(sets=["scenario.encounters=[crossing, roundabout]"])
    msg = str(err.value)
    assert "\n" not in msg
    assert "scenario.encounters" in msg and "roundabout" in msg
    assert all(k in msg for k in ENCOUNTER_KINDS)


def test_unknown_model_kind_is_one_line_listing_the_valid_ones() -> None:
    with pytest.raises(SightlineError) as err:
        build_config(sets=["model.name=transformer"])
    msg = str(err.value)
    assert "\n" not in msg
    assert "model.name" in msg and "transformer" in msg
    assert all(k in msg for k in MODEL_NAMES)


# ---------------------------------------------------------------- the report reads a model folder's files

_CV_TABLE = pd.DataFrame(
    {"metric": ["F1-Score", "AUC"], "mean": [0.5, 0.75], "95% CI": ["[0.4, 0.6]", "[0.7, 0.8]"]}
)


def _model_folder(
    root: Path, name: str, kind: str, data: dict[str, object], metrics: dict[str, object]
) -> Path:
    folder = root / name
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"model": {"name": kind}, "data": data}))
    (folder / "metrics.json").write_text(json.dumps(metrics))
    _CV_TABLE.to_csv(folder / "cv_table.csv", index=False)
    return folder


def test_model_variant_of_a_training_config() -> None:
    assert model_variant_of({"data": {"features": "gt", "v2v_ttc": False}}) == ModelVariant.ORACLE
    assert model_variant_of({"data": {"features": "fused", "v2v_ttc": True}}) == ModelVariant.INTENT
    assert model_variant_of({"data": {"features": "fused", "v2v_ttc": False}}) == ModelVariant.PERCEIVED
    assert model_variant_of({}) == ModelVariant.PERCEIVED


def test_table_one_reads_kind_and_variant_from_the_folder_not_its_name(tmp_path: Path) -> None:
    models = tmp_path / "models"
    # names that the old folder-name parser would read as (tcn, perceived), (lstm, oracle), (x, perceived)
    _model_folder(models, "tcn-abc", "gru", {"features": "gt"}, {"trained_on": "train_cross4"})
    _model_folder(
        models,
        "lstm-oracle-1",
        "ttc",
        {"features": "fused"},
        {"trained_on": "train_cross4", "variant": "intent"},
    )
    _model_folder(
        models, "x", "lstm", {"features": "fused", "v2v_ttc": False}, {"trained_on": "train_cross4"}
    )
    tables = report.read_cv_tables(models)
    got = {(cv.name, cv.kind, cv.variant) for cv in tables}
    assert got == {
        ("tcn-abc", "gru", ModelVariant.ORACLE),  # written before the variant was recorded: config.json
        ("lstm-oracle-1", "ttc", ModelVariant.INTENT),  # metrics.json's recorded variant
        ("x", "lstm", ModelVariant.PERCEIVED),
    }
    table = report.table_one(tables)
    rows = {(r["model"], r["features"], r["trained on"]) for _, r in table.iterrows()}
    assert rows == {
        ("gru", "ground truth (oracle)", "cross4"),
        ("ttc", "perceived + V2V intent", "cross4"),
        ("lstm", "perceived", "cross4"),
    }
    assert set(table["F1-Score"]) == {"0.500 [0.4, 0.6]"}


def test_a_model_folder_without_a_readable_config_is_a_one_line_error(tmp_path: Path) -> None:
    folder = _model_folder(tmp_path / "models", "gru-1", "gru", {}, {})
    (folder / "config.json").write_text("{broken")
    with pytest.raises(SightlineError) as err:
        report.read_cv_tables(tmp_path / "models")
    assert "config.json" in str(err.value) and "\n" not in str(err.value)
