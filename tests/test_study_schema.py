"""Study files: malformed files give one line naming the field and exit 2; sweeps, geometry, registry."""

from __future__ import annotations

from pathlib import Path

import pytest

from sightline.studies.cli import main

BASE = """\
name: t
networks: [cross4]
runs: 4
"""

# (extra YAML appended to / replacing BASE, text the error line must contain)
MALFORMED: list[tuple[str, str, str]] = [
    ("int_name", "name: 5\nnetworks: [cross4]\nruns: 4\n", "name"),
    ("space_name", "name: my study\nnetworks: [cross4]\nruns: 4\n", "name"),
    ("unknown_top_key", BASE + "colour: red\n", "colour"),
    ("negative_runs", "name: t\nnetworks: [cross4]\nruns: -3\n", "runs"),
    ("string_runs", "name: t\nnetworks: [cross4]\nruns: many\n", "runs"),
    ("zero_runs", "name: t\nnetworks: [cross4]\nruns: 0\n", "runs"),
    ("empty_networks", "name: t\nnetworks: []\nruns: 4\n", "networks"),
    ("unknown_network", "name: t\nnetworks: [atlantis]\nruns: 4\n", "networks"),
    ("missing_networks", "name: t\nruns: 4\n", "networks"),
    ("negative_seed", BASE + "seed: -1\n", "seed"),
    ("empty_sweep", BASE + "sweep: {grid: {v2v.penetration: []}}\n", "sweep"),
    ("sweep_unknown_root", BASE + "sweep: {grid: {weather.rain: [1]}}\n", "sweep.grid.weather.rain"),
    ("sweep_unknown_leaf", BASE + "sweep: {grid: {occlusion.setbak_m: [1]}}\n", "occlusion.setbak_m"),
    ("sweep_bad_type", BASE + "sweep: {grid: {v2v.penetration: [lots]}}\n", "v2v.penetration"),
    ("sweep_out_of_range", BASE + "sweep: {zip: {v2v.channel.loss: [0.1, 1.5]}}\n", "v2v.channel.loss"),
    ("zip_lengths", BASE + "sweep: {zip: {v2v.penetration: [0, 1], v2v.channel.loss: [0.1]}}\n", "zip"),
    ("grid_and_zip", BASE + "sweep: {grid: {v2v.penetration: [0]}, zip: {v2v.penetration: [1]}}\n", "both"),
    ("sweep_unknown_part", BASE + "sweep: {random: {v2v.penetration: [0]}}\n", "sweep.random"),
    ("sweep_not_list", BASE + "sweep: {grid: {v2v.penetration: 0.5}}\n", "sweep.grid.v2v.penetration"),
    ("unknown_model", BASE + "model: {kinds: [transformer]}\n", "model.kinds"),
    ("bad_retrain", BASE + "model: {retrain: sometimes}\n", "model.retrain"),
    ("retrain_none_no_path", BASE + "model: {retrain: none}\n", "model.path"),
    ("model_path_missing", BASE + "model: {retrain: none, path: /nonexistent/model}\n", "model.path"),
    ("train_runs_zero", BASE + "model: {train_runs: 0}\n", "model.train_runs"),
    (
        "twins_after_cooperative_training",
        BASE + "evaluation: {twins: true}\nmodel: {train_set: {v2v.penetration: 1.0}}\n",
        "model.train_set",
    ),
    (
        "ego_only_cell_after_cooperative_training",
        BASE + "sweep: {grid: {v2v.penetration: [0.0, 1.0]}}\nmodel: {train_set: {v2v.penetration: 1}}\n",
        "cells at v2v.penetration 0",
    ),
    (
        "per_cell_twins_after_cooperative_training",
        BASE + "model: {retrain: per_cell}\nevaluation: {twins: true}\n",
        "ego_only and reference twins",
    ),
    ("intent_without_cv", BASE + "model: {intent: true}\n", "cv_folds"),
    ("cv_operating_point_without_cv", BASE + "model: {config: {eval: {operating_point: cv}}}\n", "cv_folds"),
    ("bad_operating_rule", BASE + "model: {config: {eval: {operating_rule: best}}}\n", "operating_rule"),
    ("intent_on_los", BASE + "perception: los\nmodel: {intent: true, cv_folds: 2}\n", "model.intent"),
    ("train_epochs_zero", BASE + "model: {config: {train: {epochs: 0}}}\n", "train.epochs"),
    ("train_unknown_key", BASE + "model: {config: {bogus: 1}}\n", "bogus"),
    ("train_set_section", BASE + "model: {train_set: {model.kinds: [gru]}}\n", "train_set"),
    ("train_set_leaf", BASE + "model: {train_set: {occlusion.enabld: false}}\n", "occlusion.enabld"),
    ("train_set_value", BASE + "model: {train_set: {v2v.penetration: 5}}\n", "v2v.penetration"),
    ("negative_setback", BASE + "occlusion: {setback_m: -1}\n", "occlusion.setback_m"),
    ("bad_buildings", BASE + "occlusion: {buildings: drawn}\n", "occlusion.buildings"),
    ("shares_over_one", BASE + "scenario: {collision_share: 2}\n", "scenario.collision_share"),
    ("zero_substeps", BASE + "sim: {substeps: 0}\n", "sim.substeps"),
    ("loss_over_one", BASE + "v2v: {channel: {loss: 1.5}}\n", "v2v.channel.loss"),
    (
        "camera_noise_str",
        BASE + "sensors: {cameras: [{bbox_noise_px: loud}]}\n",
        "sensors.cameras.0.bbox_noise_px",
    ),
    ("camera_rig_unknown", BASE + "sensors: {cameras: gopro}\n", "sensors.cameras"),
    ("section_not_mapping", BASE + "v2v: 3\n", "v2v"),
    ("unknown_executor", BASE + "execution: {executor: slurm}\n", "execution.executor"),
    ("zero_workers", BASE + "execution: {workers: 0}\n", "execution.workers"),
    ("negative_bootstrap", BASE + "evaluation: {bootstrap: -5}\n", "evaluation.bootstrap"),
    ("bad_perception", BASE + "perception: magic\n", "perception"),
    ("bad_yaml", "name: [unclosed\nnetworks: [cross4\n", "invalid YAML"),
    ("tab_yaml", "name: t\n\tnetworks: [cross4]\n", "invalid YAML"),
    ("root_list", "- name\n- t\n", "(root)"),
]


@pytest.mark.parametrize(("label", "text", "field"), MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_study_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], label: str, text: str, field: str
) -> None:
    path = tmp_path / f"{label}.yaml"
    path.write_text(text)
    assert main(["study", "validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("error: ") and field in err[0], err[0]
    assert "Traceback" not in err[0]


def test_malformed_count() -> None:
    assert len(MALFORMED) >= 25


def test_run_reports_first_problem(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(BASE + "seed: -2\ncolour: 1\n")
    assert main(["study", "run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "seed" in err[0] and "and 1 more" in err[0]
    assert not (tmp_path / "o").exists()


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["study", "validate", str(tmp_path / "nope.yaml")]) == 2
    assert "not found" in capsys.readouterr().err


def test_every_problem_listed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("name: t\nnetworks: [cross4]\nruns: -1\nseed: -2\ncolour: 1\n")
    assert main(["study", "validate", str(path)]) == 2
    err = capsys.readouterr().err
    for field in ("runs", "seed", "colour"):
        assert field in err


@pytest.mark.parametrize("path", sorted(Path("studies").glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_studies_validate(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["study", "validate", str(path)]) == 0, capsys.readouterr().err
    text = path.read_text()
    assert text.startswith("#"), "each shipped study is documented at its top"


def test_sweep_expansion_grid_times_zip() -> None:
    from sightline.studies.schema import StudySpec

    study = StudySpec.model_validate(
        {
            "name": "s",
            "networks": ["cross4", "tjunction"],
            "runs": 2,
            "model": {"train_set": {"v2v.penetration": 0.7}},
            "sweep": {
                "grid": {"occlusion.setback_m": [0.5, 1.0]},
                "zip": {"v2v.penetration": [0.0, 1.0, 0.5], "v2v.channel.loss": [0.0, 0.1, 0.2]},
            },
        }
    )
    cells = study.cells
    assert len(cells) == 2 * 2 * 3
    assert len({c.id for c in cells}) == len(cells)
    c = cells[-1]
    assert c.network == "tjunction" and c.config.occlusion.setback_m == 1.0
    assert c.config.v2v.penetration == 0.5 and c.config.v2v.channel.loss == 0.2
    assert cells[0].config.v2v.channel.loss == 0.0


def test_train_set_changes_the_training_runs_only() -> None:
    """``model.train_set`` keys apply to the training dataset's config; the cells keep theirs."""
    from sightline.studies.runner import plan_datasets
    from sightline.studies.schema import StudySpec

    for retrain in ("per_network", "per_cell"):
        study = StudySpec.model_validate(
            {
                "name": "s",
                "networks": ["cross4"],
                "runs": 2,
                "occlusion": {"enabled": True},
                "model": {"retrain": retrain, "train_set": {"occlusion.enabled": False}},
            }
        )
        cells = study.cells
        datasets, train_of = plan_datasets(study, cells)
        by_id = {d.id: d for d in datasets}
        train = by_id[train_of[cells[0].id]]
        assert by_id[cells[0].id].config.occlusion.enabled
        assert not train.config.occlusion.enabled and not train.config.model.train_set


def test_unknown_executor_lists_valid() -> None:
    from sightline.cosim.errors import ConfigError
    from sightline.studies.executors import make_executor

    with pytest.raises(ConfigError, match="valid: local, ray"):
        make_executor("slurm", 1, None, 0)


def test_perception_registry_is_what_the_schema_names() -> None:
    from typing import get_args

    from sightline.core.errors import ConfigError
    from sightline.cosim.perception import PERCEPTIONS, perception
    from sightline.studies.schema import CellConfig

    assert set(get_args(CellConfig.model_fields["perception"].annotation)) == {"auto", *PERCEPTIONS}
    assert perception("los") is PERCEPTIONS["los"] and perception("auto") in PERCEPTIONS.values()
    with pytest.raises(ConfigError, match="valid: auto, los, pipeline"):
        perception("radar")


@pytest.mark.sumo
def test_generated_buildings_match_shipped_cross4() -> None:
    import numpy as np

    from sightline.cosim.buildings import corner_buildings
    from sightline.cosim.networks import load_network, resolve_network

    net = load_network(resolve_network("cross4"))
    gen = corner_buildings(net, setback_m=0.75, size_m=4.0)
    assert len(gen) == 4
    shipped = sorted(
        tuple(np.round(p.min(axis=0), 1)) + tuple(np.round(p.max(axis=0), 1)) for p in net.footprints.polygons
    )
    mine = sorted(tuple(np.round(p.min(axis=0), 1)) + tuple(np.round(p.max(axis=0), 1)) for p in gen.polygons)
    assert shipped == mine
    far = corner_buildings(net, setback_m=2.0, size_m=3.0)
    assert all(np.abs(p).min() >= 2.3 for p in far.polygons)
    assert len(corner_buildings(load_network(resolve_network("tjunction")), 0.5, 2.0)) == 3


def test_sensor_rate_sweep_cells_carry_their_frame_period() -> None:
    """A study sweeping ``sim.sensor_rate_hz`` writes each cell's own frame period into its data
    folders' ``meta.json`` (what every time-based metric of the cell then counts frames in)."""
    from sightline.studies.runner import dataset_meta, plan_datasets
    from sightline.studies.schema import StudySpec

    study = StudySpec.model_validate(
        {
            "name": "rates",
            "networks": ["cross4"],
            "runs": 2,
            "evaluation": {"twins": True},
            "model": {"train_set": {"v2v.penetration": 0.7}},
            "sweep": {"grid": {"sim.sensor_rate_hz": [7.4, 5.0, 10.0]}},
        }
    )
    datasets, _ = plan_datasets(study, study.cells)
    periods = {}
    for ds in datasets:
        if ds.id.startswith("train"):
            continue
        metas = {v: dataset_meta(study, ds, v) for v in ds.variants}
        assert len({m.frame_dt_s for m in metas.values()}) == 1, "twins share the cell's time base"
        periods[ds.config.sim.sensor_rate_hz] = metas["main"].frame_dt_s
    # SUMO steps in whole milliseconds: 1/(7.4*5) -> 27 ms, 1/(5*5) -> 40 ms, 1/(10*5) -> 20 ms
    assert periods == pytest.approx({7.4: 0.135, 5.0: 0.2, 10.0: 0.1}, abs=1e-12)


@pytest.mark.parametrize(
    "extra",
    [
        "",
        "evaluation: {twins: true}\nmodel: {train_set: {v2v.penetration: 0.7}}\n",
        "evaluation: {twins: true}\nv2v: {penetration: 0.0}\n",
        "evaluation: {twins: true}\nocclusion: {enabled: false}\n",
        "model: {retrain: per_cell}\nevaluation: {twins: true}\nsweep: {grid: {v2v.penetration: [0, 0.5]}}\n",
        "model: {train_set: {v2v.penetration: 0.7}}\nsweep: {grid: {v2v.penetration: [0.0, 1.0]}}\n",
    ],
    ids=["defaults", "mixed_training", "ego_only_study", "no_buildings", "per_cell_below_1", "mixed_sweep"],
)
def test_models_that_saw_ego_only_tracks_may_score_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: str
) -> None:
    """The coverage rule refuses only a penetration-1 training set scoring ego-only tracks: the defaults
    (no twins, one cell at penetration 1), a mixed training set, an ego-only study, twins without
    buildings (there are none) and per-cell training below penetration 1 are all valid."""
    path = tmp_path / "s.yaml"
    path.write_text(BASE + extra)
    assert main(["study", "validate", str(path)]) == 0, capsys.readouterr().err
