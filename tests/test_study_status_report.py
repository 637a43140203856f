"""Sensing status shares of a study cell (hand-built tables, analytic shares), the ``los`` perception's
``cam_status``, and the report's tables and figures on a synthetic 20-cell study folder (no SUMO)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sightline.core.tables import CAM_STATUSES, LIDAR_STATUSES
from sightline.cosim.perception import perceive_los
from sightline.sensors.geometry import Footprints
from sightline.studies import report
from sightline.studies.evaluate import pre_impact_frames, status_shares
from sightline.studies.runner import summary_frame
from sightline.studies.schema import CellConfig

# ---------------------------------------------------------------- status shares


def _runs() -> pd.DataFrame:
    """Run 0: collision at frame 4; run 1: safe; run 2: collision at frame 3 but failed (not ok)."""
    return pd.DataFrame(
        {
            "run_id": [0, 1, 2],
            "collision": [True, False, True],
            "collision_frame": [4, -1, 3],
            "status": ["ok", "ok", "error: boom"],
        }
    )


def _frames(with_lidar: bool = True) -> pd.DataFrame:
    """One (v0 -> v1) track per run. Run 0's pre-impact frames 0..3: three occluded_building, one
    detected (camera); LiDAR: two detected, one out_of_range, one too_few_points. Frames from 4 on and
    the other runs hold statuses that must not count."""
    rows = []
    cam0 = ["occluded_building", "detected", "occluded_building", "occluded_building", "out_of_fov", "missed"]
    lid0 = ["detected", "out_of_range", "detected", "too_few_points", "occluded_vehicle", "occluded_vehicle"]
    for f in range(6):
        rows.append(
            {"run_id": 0, "frame": f, "ego_id": "v0", "target_id": "v1", "cam": cam0[f], "lid": lid0[f]}
        )
    for run in (1, 2):
        for f in range(5):
            rows.append(
                {
                    "run_id": run,
                    "frame": f,
                    "ego_id": "v0",
                    "target_id": "v1",
                    "cam": "missed",
                    "lid": "detected",
                }
            )
    df = pd.DataFrame(rows).rename(columns={"cam": "cam_status", "lid": "lidar_status"})
    return df if with_lidar else df.drop(columns="lidar_status")


def test_pre_impact_frames_are_the_ok_collision_runs_before_impact() -> None:
    pre = pre_impact_frames(_runs(), _frames())
    assert pre["run_id"].tolist() == [0, 0, 0, 0]
    assert pre["frame"].tolist() == [0, 1, 2, 3]


def test_status_shares_analytic() -> None:
    shares = status_shares(_runs(), _frames())
    assert shares["cam_share_occluded_building"] == pytest.approx(0.75)
    assert shares["cam_share_detected"] == pytest.approx(0.25)
    for s in ("out_of_range", "out_of_fov", "occluded_vehicle", "too_small", "missed"):
        assert shares[f"cam_share_{s}"] == 0.0  # every status of the contract has a key
    assert shares["lidar_share_detected"] == pytest.approx(0.5)
    assert shares["lidar_share_out_of_range"] == pytest.approx(0.25)
    assert shares["lidar_share_too_few_points"] == pytest.approx(0.25)
    assert shares["lidar_share_occluded_vehicle"] == 0.0
    assert shares["cam_status_n"] == 4.0 and shares["lidar_status_n"] == 4.0
    assert sum(shares[f"cam_share_{s}"] for s in CAM_STATUSES) == pytest.approx(1.0)
    assert sum(shares[f"lidar_share_{s}"] for s in LIDAR_STATUSES) == pytest.approx(1.0)


def test_status_shares_both_directions_of_a_pair_count() -> None:
    frames = _frames()
    back = frames[frames["run_id"] == 0].assign(ego_id="v1", target_id="v0", cam_status="out_of_range")
    shares = status_shares(_runs(), pd.concat([frames, back], ignore_index=True))
    # 8 pre-impact rows: 3 occluded_building, 1 detected, 4 out_of_range
    assert shares["cam_share_occluded_building"] == pytest.approx(3 / 8)
    assert shares["cam_share_out_of_range"] == pytest.approx(0.5)
    assert shares["cam_status_n"] == 8.0


def test_status_shares_absent_columns_prefix_and_empty() -> None:
    gt_only = _frames().drop(columns=["cam_status", "lidar_status"])
    assert status_shares(_runs(), gt_only) == {}
    cam_only = status_shares(_runs(), _frames(with_lidar=False), prefix="ego_only_")
    assert set(cam_only) == {f"ego_only_cam_share_{s}" for s in CAM_STATUSES} | {"ego_only_cam_status_n"}
    assert cam_only["ego_only_cam_share_occluded_building"] == pytest.approx(0.75)
    safe = _runs().assign(collision=False, collision_frame=-1)
    none = status_shares(safe, _frames())
    assert none["cam_status_n"] == 0.0 and math.isnan(none["cam_share_detected"])


def test_status_shares_unknown_value_gets_its_own_key() -> None:
    frames = _frames()
    frames.loc[(frames["run_id"] == 0) & (frames["frame"] == 1), "cam_status"] = "glare"
    shares = status_shares(_runs(), frames)
    assert shares["cam_share_glare"] == pytest.approx(0.25)
    assert shares["cam_share_detected"] == 0.0
    assert sum(v for k, v in shares.items() if k.startswith("cam_share_")) == pytest.approx(1.0)


def test_summary_frame_carries_the_sensing_keys() -> None:
    res = {
        "id": "c000_cross4",
        "network": "cross4",
        "values": {},
        "runs": 4,
        "runs_ok": 4,
        "runs_failed": 0,
        "collision_share": 0.5,
        "models": {"lstm": {"metrics": {"f1": 0.5}}},
        "sensing": {"cam_share_detected": 0.25, "ego_only_cam_share_detected": 0.5},
    }
    old = {k: v for k, v in res.items() if k != "sensing"}  # a cell.json written before the shares
    df = summary_frame(None, [res, {**old, "id": "c001_cross4"}], ("lstm",))  # type: ignore[arg-type]
    assert df.loc[0, "cam_share_detected"] == 0.25 and df.loc[0, "ego_only_cam_share_detected"] == 0.5
    assert math.isnan(float(df["cam_share_detected"].iloc[1]))


# ---------------------------------------------------------------- the los perception's cam_status


def test_los_cam_status_range_then_building() -> None:
    config = CellConfig()
    reach = config.sensors.max_camera_range_m
    wall = Footprints(polygons=(np.array([[1.0, -0.5], [1.5, -0.5], [1.5, 0.5], [1.0, 0.5]]),))
    targets = [(2.0, 0.0), (2.0, 2.0), (reach + 1.0, 0.0), (0.5 * reach + 2.0, 0.5 * reach)]
    rows = []
    for f, (x, y) in enumerate(targets):
        rows.append(
            {
                "run_id": 0,
                "frame": f,
                "time_s": 0.135 * f,
                "ego_id": "v0",
                "target_id": "v1",
                "ego_x_m": 0.0,
                "ego_y_m": 0.0,
                "ego_heading_rad": 0.0,
                "ego_speed_mps": 0.0,
                "tgt_x_m": x,
                "tgt_y_m": y,
                "tgt_heading_rad": 0.0,
                "tgt_speed_mps": 0.0,
                "gt_d_m": math.hypot(x, y),
                "gt_theta_rad": -math.atan2(y, x),
            }
        )
    out = perceive_los(rows, config, wall, np.random.default_rng(0))
    status = [r["cam_status"] for r in sorted(out, key=lambda r: r["frame"])]
    assert status == ["occluded_building", "detected", "out_of_range", "detected"]
    assert [r["mode"] == "ego" for r in sorted(out, key=lambda r: r["frame"])] == [
        s == "detected" for s in status
    ]
    free = perceive_los(
        rows,
        config.model_copy(update={"occlusion": config.occlusion.model_copy(update={"enabled": False})}),
        wall,
        np.random.default_rng(0),
    )
    assert sorted(r["cam_status"] for r in free) == ["detected", "detected", "detected", "out_of_range"]


# ---------------------------------------------------------------- the report on a synthetic study

SETBACKS = (0.1, 0.3, 0.75, 1.5, 3.0)
SIZES = (2.0, 4.0)


def _synthetic_study(root: Path, with_shares: bool = True, with_lidar: bool = False) -> Path:
    """A finished 20-cell study folder (2 networks x 5 setbacks x 2 sizes) with only what the report
    reads: manifest.json and summary.csv (no cell folders)."""
    rng = np.random.default_rng(5)
    rows, cells = [], []
    index = 0
    for net in ("cross4", "tjunction"):
        for sb in SETBACKS:
            for size in SIZES:
                cid = f"c{index:03d}_{net}_setback_m-{sb}_size_m-{size}"
                cells.append({"id": cid, "index": index, "network": net, "values": {}})
                f1 = 0.4 + 0.1 * np.log10(sb * 10) + rng.normal(0, 0.02)
                wtl = 0.3 - 0.2 * sb + rng.normal(0, 0.02)
                row = {
                    "cell": cid,
                    "network": net,
                    "occlusion.setback_m": sb,
                    "occlusion.size_m": size,
                    "runs": 12,
                    "runs_ok": 12,
                    "runs_failed": 0,
                    "collision_share": 5 / 12,
                    "precision": 0.6,
                    "precision_lo": 0.5,
                    "precision_hi": 0.7,
                    "recall": 0.5,
                    "recall_lo": 0.4,
                    "recall_hi": 0.6,
                    "f1": f1,
                    "f1_lo": f1 - 0.07,
                    "f1_hi": f1 + 0.07,
                    "auc": 0.8,
                    "auc_lo": 0.7,
                    "auc_hi": 0.9,
                    "tta_median_s": 1.0 + 0.3 * sb,
                    "tta_median_s_lo": 0.8 + 0.3 * sb,
                    "tta_median_s_hi": 1.2 + 0.3 * sb,
                    "n_prefixes": 1234.0,
                    "n_twins": 5.0,
                    "wtl_s": wtl,
                    "wtl_s_lo": wtl - 0.1,
                    "wtl_s_hi": wtl + 0.1,
                    "model": "lstm",
                }
                if with_shares:
                    occ = max(0.0, 0.6 - 0.18 * sb)
                    row.update({f"cam_share_{s}": 0.0 for s in CAM_STATUSES})
                    row.update(
                        cam_share_occluded_building=occ,
                        cam_share_out_of_fov=0.1,
                        cam_share_detected=0.9 - occ,
                        cam_status_n=40.0,
                    )
                    if with_lidar:
                        row.update({f"lidar_share_{s}": 0.0 for s in LIDAR_STATUSES})
                        row.update(lidar_share_detected=1 - occ, lidar_share_occluded_building=occ)
                        row["lidar_status_n"] = 40.0
                rows.append(row)
                index += 1
    root.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(root / "summary.csv", index=False)
    manifest = {
        "study": {
            "name": "synthetic",
            "description": "x",
            "runs": 12,
            "networks": ["cross4", "tjunction"],
            "model": {"kinds": ["lstm"]},
        },
        "seed": 1,
        "cells": cells,
        "sweep_keys": ["occlusion.setback_m", "occlusion.size_m"],
        "datasets": [{"perception": "los"}],
        "versions": {},
    }
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


def test_main_table_is_compact_with_ci_text(tmp_path: Path) -> None:
    summary = pd.read_csv(_synthetic_study(tmp_path / "s") / "summary.csv")
    keys = ["occlusion.setback_m", "occlusion.size_m"]
    main = report.main_table(summary, keys)
    assert list(main.columns) == [
        "cell", "network", "setback_m", "size_m", "runs", "collisions",
        "F1 (prefix)", "AUC (prefix)", "recall (prefix)", "median TTA of detected runs (s)", "WTL (s)",
    ]  # fmt: skip
    assert main.loc[0, "cell"] == "c000" and main.loc[0, "setback_m"] == "0.1"
    assert main.loc[0, "collisions"] == 5
    assert main.loc[0, "AUC (prefix)"] == "0.80 [0.70, 0.90]"
    assert report.ci_text(0.12, 0.05, 0.19) == "0.12 [0.05, 0.19]"
    assert report.ci_text(0.12) == "0.12" and report.ci_text(math.nan, 0, 1) == "-"
    details = report.detail_table(summary, keys)
    assert details.loc[0, "folder"] == summary.loc[0, "cell"]
    assert details.loc[0, "precision (prefix)"] == "0.600 [0.500, 0.700]"
    assert details.loc[0, "n_prefixes"] == 1234
    assert not {"f1", "f1_lo", "auc", "wtl_s", "cam_share_detected"} & set(details.columns)
    shares = report.status_table(summary, keys)
    assert shares.loc[0, "cam occluded building"] == f"{100 * (0.6 - 0.018):.0f}%"
    assert shares.loc[0, "cam frames"] == 40
    assert report.status_table(
        summary.drop(columns=[c for c in summary.columns.astype(str) if "_share_" in c]), keys
    ).empty


def test_figures_small_multiples_heatmaps_and_status_bars(tmp_path: Path) -> None:
    summary = pd.read_csv(_synthetic_study(tmp_path / "s", with_lidar=True) / "summary.csv")
    keys = ["occlusion.setback_m", "occlusion.size_m"]
    f = report.fig_sweep_curves(summary, keys[0], keys[1:], tmp_path / "curves.png", "t")
    g = report.fig_sweep_curves(summary, keys[1], keys[:1], tmp_path / "curves_size.png", "t")
    assert f is not None and g is not None

    wide, tall = cv2_rgb(f), cv2_rgb(g)
    assert tall.shape[0] > 2 * wide.shape[0]  # one row of panels per other-key value (2 vs 5)
    for metric in ("tta_median_s", "wtl_s"):
        assert report.fig_heatmap(summary, keys, metric, tmp_path / f"h_{metric}.png") is not None
    assert report.fig_heatmap(summary, keys, "no_such_metric", tmp_path / "none.png") is None
    bars = report.fig_status_shares(summary, keys, tmp_path / "status.png")
    assert bars is not None
    image = cv2_rgb(bars)
    assert image.shape[1] > image.shape[0]  # two panels (camera, LiDAR) side by side
    no_shares = summary.drop(
        columns=[c for c in summary.columns.astype(str) if "_share_" in c or c.endswith("_status_n")]
    )
    assert report.fig_status_shares(no_shares, keys, tmp_path / "none.png") is None


def test_signed_heatmap_is_diverging_around_zero(tmp_path: Path) -> None:
    summary = pd.read_csv(_synthetic_study(tmp_path / "s") / "summary.csv")
    keys = ["occlusion.setback_m", "occlusion.size_m"]
    summary["wtl_s"] = np.where(summary["occlusion.setback_m"] < 1.0, 0.5, -0.5)
    out = report.fig_heatmap(summary, keys, "wtl_s", tmp_path / "wtl.png")
    assert out is not None
    image = cv2_rgb(out)
    # RdBu_r: positive squares red, negative ones blue, both of the same (extreme) strength
    rgb = image.astype(int)
    reds = (rgb[..., 0] - rgb[..., 2] > 60).sum()
    blues = (rgb[..., 2] - rgb[..., 0] > 60).sum()
    assert reds > 20_000 and blues > 20_000  # the squares, not only the colour bar (~3000 pixels)


def cv2_rgb(path: Path) -> np.ndarray:
    import cv2

    image = cv2.imread(str(path))
    assert image is not None, path
    return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))


@pytest.mark.parametrize("with_shares", [True, False])
def test_write_report_synthetic_20_cells(tmp_path: Path, with_shares: bool) -> None:
    root = _synthetic_study(tmp_path / "s", with_shares=with_shares)
    out = report.write_report(root)
    page = out.read_text()
    md = (root / "report.md").read_text()
    assert "<details>" in page and "<details>" in md
    assert "| cell | network | setback_m | size_m | runs | collisions | F1 (prefix) | AUC (prefix) |" in md
    figures = {p.name for p in (root / "figures").glob("*.png")}
    assert {"sweep_occlusion_setback_m.png", "sweep_occlusion_size_m.png", "heatmap_tta.png"} <= figures
    assert "heatmap_wtl.png" in figures
    assert ("status_shares.png" in figures) == with_shares
    assert page.count("data:image/png;base64,") == len(figures)
    assert ("Sensing status shares" in md) == with_shares


def test_label_noise_onset_names_the_first_share_whose_ci_is_below_the_clean_one() -> None:
    key = "model.config.train.label_flip"
    summary = pd.DataFrame(
        {
            "network": ["n"] * 4,
            key: [0.1, 0.0, 0.02, 0.3],
            "f1": [0.70, 0.80, 0.78, 0.50],
            "f1_lo": [0.65, 0.75, 0.72, 0.45],
            "f1_hi": [0.74, 0.85, 0.83, 0.55],
        }
    )
    note = report.label_noise_onset(summary, key)
    assert note is not None
    assert "F1 0.800 [0.750, 0.850] at flip share 0" in note
    assert "first below it at 0.1 (F1 0.700)" in note
    flat = summary.assign(f1_hi=0.9)
    assert "no share tested falls below it" in str(report.label_noise_onset(flat, key))
    assert report.label_noise_onset(summary.drop(columns=["f1_lo"]), key) is None
