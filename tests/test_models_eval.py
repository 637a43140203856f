"""Dataset windows, folds, determinism, label flipping, cross-validation (models.evaluation)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sightline.models.config import build_config
from sightline.models.dataset import build_tracks, make_windows
from sightline.models.errors import DataTableError, ModelsError, TrainConfigError
from sightline.models.evaluation import cross_validate, split_folds
from sightline.models.tables import validate_tables
from sightline.models.training import train_model
from tests.synthetic import WHOLE_FIT, synthetic_tables

FAST = ["model.hidden=8", "model.channels=8", "model.levels=2", "train.epochs=2", *WHOLE_FIT]


@pytest.fixture(scope="module")
def tables():  # type: ignore[no-untyped-def]
    return synthetic_tables(40, seed=2, n_frames=30, error_runs=2)


def test_error_runs_skipped_and_windows_anchored(tables) -> None:  # type: ignore[no-untyped-def]
    runs, frames = tables
    data = validate_tables(runs, frames)
    assert len(data.runs) == 40
    cfg = build_config(sets=["data.window.length=6"])
    tracks = build_tracks(data, cfg.data)
    w = make_windows(tracks)
    assert len(w) == 80
    assert ((w["stop"] - w["start"]) <= 6).all()
    assert (w["first"] == tracks.offsets[w["track"]]).all()
    for row in w.itertuples():
        last = int(tracks.frame[row.stop - 1])
        cf = int(tracks.keys["collision_frame"].iat[row.track])
        lo, hi = tracks.offsets[row.track], tracks.offsets[row.track + 1]
        if row.collision:
            assert last == cf
        else:
            assert last == tracks.frame[lo + int(np.nanargmin(tracks.gt_d_m[lo:hi]))]


def test_hold_value_for_missing_frames() -> None:
    runs, frames = synthetic_tables(3, seed=1, dropout=0.3, n_frames=20)
    tracks = build_tracks(validate_tables(runs, frames), build_config().data)
    rows = np.flatnonzero(tracks.mode == 2)
    rows = rows[np.isin(rows - 1, np.flatnonzero(np.isfinite(tracks.held[:, 0])))]
    rows = rows[~np.isin(rows, tracks.offsets)]
    assert len(rows)
    np.testing.assert_array_equal(tracks.held[rows, 0], tracks.held[rows - 1, 0])


def test_folds_grouped_and_stratified(tables) -> None:  # type: ignore[no-untyped-def]
    runs, frames = tables
    tracks = build_tracks(validate_tables(runs, frames), build_config().data)
    w = make_windows(tracks)
    folds = split_folds(w, 5, seed=0)
    seen: set[int] = set()
    overall = w.groupby("run_id")["collision"].first().mean()
    for tr, te in folds:
        test_runs = set(w.iloc[te]["run_id"])
        assert not test_runs & set(w.iloc[tr]["run_id"])
        assert not test_runs & seen
        seen |= test_runs
        frac = w.iloc[te].groupby("run_id")["collision"].first().mean()
        assert abs(frac - overall) < 0.15
    assert seen == set(w["run_id"])
    with pytest.raises(ModelsError, match=r"eval\.folds=50"):
        split_folds(w, 50, seed=0)


def test_split_folds_kept_per_process_equals_a_fresh_split(tables) -> None:  # type: ignore[no-untyped-def]
    """A split :func:`split_folds` kept is the one sklearn gives for those labels, runs, folds and seed;
    other labels, another seed or other run ids split anew; and a kept split cannot be written to."""
    from sightline.models import dataset

    runs, frames = tables
    w = make_windows(build_tracks(validate_tables(runs, frames), build_config().data))
    dataset._SPLITS.clear()
    first = split_folds(w, 3, seed=1)
    assert len(dataset._SPLITS) == 1
    again = split_folds(w.copy(), 3, seed=1)
    assert len(dataset._SPLITS) == 1 and again is not first
    dataset._SPLITS.clear()
    fresh = split_folds(w, 3, seed=1)
    for (a, b), (c, d) in zip(again, fresh, strict=True):
        assert np.array_equal(a, c) and np.array_equal(b, d)
    with pytest.raises(ValueError, match="read-only"):
        again[0][0][0] = 0
    other_seed = split_folds(w, 3, seed=2)
    assert any(not np.array_equal(a, c) for (a, _), (c, _) in zip(other_seed, fresh, strict=True))
    shifted = w.assign(run_id=w["run_id"] + 1)
    split_folds(shifted, 3, seed=1)
    assert len(dataset._SPLITS) == 3
    named = w.assign(run_id=w["run_id"].astype(str))
    split_folds(named, 3, seed=1)
    assert len(dataset._SPLITS) == 3  # object run ids are split anew every time, never kept


def test_training_is_deterministic(tables) -> None:  # type: ignore[no-untyped-def]
    runs, frames = tables
    cfg = build_config(sets=[*FAST, "train.seed=7"])
    a = train_model(frames, runs, cfg)
    b = train_model(frames, runs, cfg)
    for (k, va), vb in zip(a.net.state_dict().items(), b.net.state_dict().values(), strict=True):
        assert torch.equal(va, vb), k
    assert a.history == b.history
    c = train_model(frames, runs, build_config(sets=[*FAST, "train.seed=8"]))
    assert not torch.equal(next(iter(a.net.parameters())), next(iter(c.net.parameters())))


def test_label_flip_counts(tables) -> None:  # type: ignore[no-untyped-def]
    runs, frames = tables
    tm = train_model(frames, runs, build_config(sets=[*FAST, "train.label_flip=0.5", "train.epochs=1"]))
    n_pos = int(runs.loc[runs["status"] == "ok", "collision"].sum()) * 2
    assert tm.fit_info["n_flipped"] == round(0.5 * n_pos)


@pytest.mark.parametrize("name", ["lstm", "ttc"])
def test_cross_validate_table(tables, name: str) -> None:  # type: ignore[no-untyped-def]
    runs, frames = tables
    cv = cross_validate(frames, runs, build_config(sets=[*FAST, f"model.name={name}", "eval.folds=3"]))
    assert list(cv.folds["fold"]) == [1, 2, 3]
    assert cv.folds["n_test_runs"].sum() == 40
    assert {"Precision", "Recall", "F1-Score", "AUC", "TTA (s)"} <= set(cv.table["metric"])
    assert ((cv.folds["auc"] >= 0) & (cv.folds["auc"] <= 1)).all()
    assert cv.per_run["run_id"].nunique() == 40


def test_bad_inputs_are_models_errors(tables) -> None:  # type: ignore[no-untyped-def]
    runs, frames = tables
    with pytest.raises(DataTableError, match="'d_m'"):
        validate_tables(runs, frames.drop(columns=["d_m"]))
    with pytest.raises(TrainConfigError, match=r"model\.hiddn"):
        build_config(sets=["model.hiddn=3"])
    with pytest.raises(TrainConfigError, match=r"train\.epochs"):
        build_config(sets=["train.epochs=many"])


def test_oracle_features_read_the_ground_truth_at_every_frame() -> None:
    """``data.features=gt`` (the oracle): channels are the true geometry, every frame observed, even the
    frames the fused features miss; the default reads the fused columns with their gaps."""
    runs, frames = synthetic_tables(4, seed=3, dropout=0.3, n_frames=20)
    data = validate_tables(runs, frames)
    raw = build_config(sets=["data.angles=raw"])
    fused = build_tracks(data, raw.data)
    oracle = build_tracks(data, build_config(sets=["data.angles=raw", "data.features=gt"]).data)
    assert (fused.mode == 2).any() and (oracle.mode == 0).all()
    np.testing.assert_array_equal(oracle.held[:, 0], data.frames["gt_d_m"].to_numpy())
    np.testing.assert_array_equal(oracle.held[:, 1], data.frames["gt_theta_rad"].to_numpy())
    seen = fused.mode != 2
    np.testing.assert_array_equal(fused.held[seen, 0], data.frames["d_m"].to_numpy()[seen])
    without = frames.drop(columns=["gt_v_mps"])
    with pytest.raises(DataTableError, match="gt_v_mps"):
        build_tracks(validate_tables(runs, without), build_config(sets=["data.features=gt"]).data)


def test_oracle_reads_a_data_folder(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Regression: the folder reader loaded only the fused columns, so ``data.features=gt`` failed on
    every real data folder ("missing column 'gt_theta_rad'")."""
    from sightline.models.tables import load_data_folder
    from tests.synthetic import write_synthetic_folder

    folder = load_data_folder(write_synthetic_folder(tmp_path / "d", n_runs=4, seed=3, n_frames=20))
    tracks = build_tracks(folder, build_config(sets=["data.angles=raw", "data.features=gt"]).data)
    np.testing.assert_array_equal(tracks.held[:, 1], folder.frames["gt_theta_rad"].to_numpy())


def test_early_stopping_keeps_the_best_epoch(tables) -> None:  # type: ignore[no-untyped-def]
    """``train.val_share``: whole runs are held out (no run on both sides), the validation loss is
    recorded per epoch, training stops ``patience`` epochs after the best one (or at ``epochs``) and the
    returned net is the best epoch's: its loss on the held-out runs equals the recorded minimum."""
    from sightline.models.dataset import validation_split, window_batch
    from sightline.models.training import prefix_loss

    runs, frames = tables
    cfg = build_config(
        sets=[*FAST, "train.epochs=30", "train.lr=0.05", "train.val_share=0.25", "train.patience=2"]
    )
    model = train_model(frames, runs, cfg)
    info = model.fit_info
    tracks = build_tracks(validate_tables(runs, frames), cfg.data)
    train_w, val_w = validation_split(make_windows(tracks), 0.25, cfg.train.seed)
    assert not set(train_w["run_id"]) & set(val_w["run_id"])
    assert info["n_sequences"] == len(train_w) and info["n_val_sequences"] == len(val_w) > 0
    losses = info["val_loss"]
    assert len(losses) == len(model.history) <= 30
    assert info["best_epoch"] == int(np.argmin(losses)) + 1 and info["best_val_loss"] == min(losses)
    assert len(losses) < 30 and len(losses) - info["best_epoch"] == 2  # it stopped, 2 epochs after the best
    val = window_batch(tracks, val_w, model.normalizer)
    with torch.no_grad():
        again = prefix_loss(model.net(val.x), val).item()
    assert again == pytest.approx(info["best_val_loss"], rel=1e-5)
    plain = train_model(frames, runs, build_config(sets=[*FAST, "train.epochs=3"]))
    assert "val_loss" not in plain.fit_info and len(plain.history) == 3
    with pytest.raises(ModelsError, match=r"train\.val_share=0\.5"):
        validation_split(make_windows(tracks).iloc[:6], 0.5, 0)


def test_held_out_operating_point_is_the_lowest_threshold_within_the_target(tables, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """``eval.operating_point: held_out``: the threshold is chosen on the runs the fit held out (none of
    them trained on), as the lowest one at which at most ``target_false_alarm`` of their non-collision
    runs alarm (their highest scores counted by hand from whole-track scores); the model's decisions,
    its saved folder and ``evaluate_model`` use it; the fixed default keeps ``eval.threshold``."""
    from sightline.models.artifact import load_model, save_model
    from sightline.models.dataset import validation_split
    from sightline.models.evaluation import evaluate_model, fit_final
    from sightline.models.scoring import score_tracks

    runs, frames = tables
    data = validate_tables(runs, frames)
    sets = [*FAST, "train.val_share=0.25", "eval.operating_point=held_out", "eval.target_false_alarm=0.25"]
    model = fit_final(data, build_config(sets=sets))
    tracks = build_tracks(data, model.config.data)
    fit_w, held_w = validation_split(make_windows(tracks), 0.25, model.config.train.seed)
    held = set(held_w["run_id"])
    assert held and not held & set(fit_w["run_id"])
    scores = score_tracks(model.net, tracks, model.normalizer)
    scores = scores[scores["run_id"].isin(held) & (scores["step"] >= model.config.data.min_prefix)]
    peak = scores.groupby("run_id")["probability"].max()
    negative = np.sort(peak[~peak.index.isin(data.runs.loc[data.runs["collision"], "run_id"])].to_numpy())
    thr = model.threshold
    assert thr == model.fit_info["operating_threshold"]
    allowed = int(np.floor(0.25 * len(negative)))
    assert (negative >= thr).sum() <= allowed  # within the target ...
    assert (negative >= np.nextafter(thr, -np.inf)).sum() > allowed  # ... and no lower threshold is
    assert model.fit_info["operating_false_alarm_rate"] == (negative >= thr).mean()
    assert model.fit_info["operating_runs"] == len(held)
    assert model.fit_info["operating_source"] == "held_out"
    assert model.fit_info["operating_rule"] == "false_alarm" and model.fit_info["operating_target"] == 0.25
    assert load_model(save_model(model, tmp_path / "m")).threshold == thr
    per_run = evaluate_model(model, data)["per_run"]
    hit = per_run.set_index("run_id")["alarm"]
    full = score_tracks(model.net, tracks, model.normalizer)
    full = full[full["step"] >= model.config.data.min_prefix].merge(data.runs[["run_id", "collision_frame"]])
    full = full[(full["collision_frame"] < 0) | (full["frame"] <= full["collision_frame"])]
    assert (hit == (full.groupby("run_id")["probability"].max() >= thr).reindex(hit.index)).all()
    fixed = fit_final(data, build_config(sets=[*FAST, "eval.threshold=0.3"]))
    assert fixed.threshold == 0.3 and "operating_threshold" not in fixed.fit_info


def test_cv_operating_point_is_chosen_on_the_pooled_test_folds(tables) -> None:  # type: ignore[no-untyped-def]
    """``eval.operating_point: cv`` with ``operating_rule: detection``: the threshold is the
    ceil(0.5 * n)-th highest test-fold score of the n collision runs (each run scored by the fold model
    that did not train on it), recorded with its rule and rates; without folds it is refused before any
    fit."""
    from sightline.models.artifact import train_validated
    from sightline.models.evaluation import fit_final

    runs, frames = tables
    data = validate_tables(runs, frames)
    sets = [*FAST, "eval.operating_point=cv", "eval.operating_rule=detection", "eval.target_detection=0.5"]
    cfg = build_config(sets=sets)
    model, cv = train_validated(data, cfg, folds=2)
    assert cv is not None
    col = np.sort(cv.per_run.loc[cv.per_run["collision"], "score"].to_numpy())[::-1]
    expected = col[int(np.ceil(0.5 * len(col))) - 1]
    assert model.threshold == expected == model.fit_info["operating_threshold"]
    assert model.fit_info["operating_source"] == "cv" and model.fit_info["operating_rule"] == "detection"
    assert model.fit_info["operating_detection_rate"] == (col >= expected).mean()
    assert model.fit_info["operating_runs"] == len(cv.per_run)
    with pytest.raises(ModelsError, match=r"operating_point: cv.*--folds"):
        train_validated(data, cfg)
    with pytest.raises(ModelsError, match=r"operating_point: cv"):
        fit_final(data, cfg)


def test_held_out_operating_point_needs_held_out_runs() -> None:
    with pytest.raises(TrainConfigError, match=r"eval\.operating_point.*train\.val_share"):
        build_config(sets=["train.val_share=0"])
    with pytest.raises(TrainConfigError, match=r"eval\.operating_point"):
        build_config(sets=["eval.operating_point=chosen"])


def test_prepared_tracks_and_length_batching(tables) -> None:  # type: ignore[no-untyped-def]
    """A fit on the tracks a study prepared once equals one that builds them itself; ``train.batching:
    length`` is seeded too, and gives other weights than ``random``."""
    from sightline.models.evaluation import fit_final, prepare

    runs, frames = tables
    data = validate_tables(runs, frames)
    cfg = build_config(sets=[*FAST[: -len(WHOLE_FIT)], "train.epochs=3"])
    own = fit_final(data, cfg)
    shared = fit_final(data, cfg, prepared=prepare(data, cfg))
    for va, vb in zip(own.net.state_dict().values(), shared.net.state_dict().values(), strict=True):
        assert torch.equal(va, vb)
    assert own.fit_info == shared.fit_info and "operating_threshold" in own.fit_info
    by_length = build_config(sets=[*FAST, "train.batching=length"])
    a, b = train_model(frames, runs, by_length), train_model(frames, runs, by_length)
    c = train_model(frames, runs, build_config(sets=FAST))
    assert all(torch.equal(p, q) for p, q in zip(a.net.parameters(), b.net.parameters(), strict=True))
    assert not torch.equal(next(iter(a.net.parameters())), next(iter(c.net.parameters())))
