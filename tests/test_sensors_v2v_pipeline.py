"""V2V channel and equipment, and the whole pipeline on a hand-built crossing with a building corner."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WHEELBASE_M, QCAR_WIDTH_M
from sightline.sensors.config import ChannelConfig, PathLossConfig, SensorsConfig, V2VConfig
from sightline.sensors.errors import UnknownNameError
from sightline.sensors.geometry import Footprints
from sightline.sensors.pipeline import ROW_KEYS, SensorPipeline
from sightline.sensors.snapshot import Snapshot
from sightline.sensors.v2v import (
    DELIVERY_CURVES,
    EXTRAPOLATIONS,
    Channel,
    body_centre_from_rear_axle,
    draw_equipment,
    rear_axle_position,
)

L, W, H = QCAR_LENGTH_M, QCAR_WIDTH_M, QCAR_HEIGHT_M
REALISTIC = ChannelConfig(model="realistic")
REAR_AXLE_M = 0.5 * QCAR_WHEELBASE_M


def test_one_wall_costs_9_db() -> None:
    fp = Footprints.from_polygons([[(5.0, -1.0), (7.0, -1.0), (7.0, 1.0), (5.0, 1.0)]])
    ch, free = Channel(REALISTIC, fp, ideal=False), Channel(REALISTIC, Footprints(), ideal=False)
    inside = ch.link_budget((0.0, 0.0), (6.0, 0.0))
    assert inside.walls == 1
    assert inside.shadowing_db == pytest.approx(9.0 + 0.4 * 1.0)
    assert free.link_budget((0.0, 0.0), (6.0, 0.0)).margin_db - inside.margin_db == pytest.approx(9.4)
    through = ch.link_budget((0.0, 0.0), (10.0, 0.0))
    assert through.walls == 2 and through.shadowing_db == pytest.approx(18.0 + 0.8)


def test_delivery_falls_with_distance() -> None:
    cfg = ChannelConfig(model="realistic", path_loss=PathLossConfig(tx_power_dbm=-20.0))
    ch = Channel(cfg, Footprints(), ideal=False)
    p = [
        ch.link_budget((0.0, 0.0), (d, 0.0)).delivery_probability for d in (1.0, 5.0, 10.0, 20.0, 40.0, 80.0)
    ]
    assert (np.diff(p) < 0).all()
    assert p[0] > 0.99 and p[-1] < 0.01
    rng = np.random.default_rng(0)
    near = sum(ch.transmit(0.0, (0.0, 0.0), (5.0, 0.0), rng) is not None for _ in range(200))
    far = sum(ch.transmit(0.0, (0.0, 0.0), (40.0, 0.0), rng) is not None for _ in range(200))
    assert near > far


def test_ideal_channel_delivers_instantly() -> None:
    ch = Channel(REALISTIC, Footprints(), ideal=True)
    assert ch.transmit(1.25, (0.0, 0.0), (1e6, 0.0), np.random.default_rng(0)) == 1.25


@pytest.mark.parametrize("p", [0.0, 0.3, 0.7, 1.0])
def test_penetration_share(p: float) -> None:
    rng = np.random.default_rng(42)
    share = np.mean([draw_equipment(["a"], p, rng)["a"] for _ in range(400)])
    assert abs(share - p) <= 0.05


def test_rear_axle_round_trip() -> None:
    xr, yr = rear_axle_position(1.0, 2.0, 0.7, REAR_AXLE_M)
    assert math.hypot(xr - 1.0, yr - 2.0) == pytest.approx(REAR_AXLE_M)
    assert body_centre_from_rear_axle(xr, yr, 0.7, REAR_AXLE_M) == pytest.approx((1.0, 2.0))


def test_config_rejects_unknown_and_bad_values() -> None:
    with pytest.raises(ValidationError):
        SensorsConfig.model_validate({"cameras": [{"bbox_noise": 1.0}]})
    with pytest.raises(ValidationError, match="valid: d435_rgb, qcar_csi_360, qcar_csi_front"):
        SensorsConfig.model_validate({"cameras": "gopro"})
    with pytest.raises(ValidationError, match="fisheye lens needs 4"):
        SensorsConfig.model_validate(
            {"cameras": [{"preset": "qcar_csi_front", "distortion": [0, 0, 0, 0, 0]}]}
        )
    with pytest.raises(ValidationError):
        V2VConfig.model_validate({"penetration": 1.5})
    with pytest.raises(ValidationError, match="ideal"):
        V2VConfig.model_validate({"channel": {"model": "magic"}})
    with pytest.raises(UnknownNameError, match="valid: "):
        EXTRAPOLATIONS.get("kalman")
    cfg = SensorsConfig.model_validate({"cameras": [{"bbox_noise_px": 3}], "noise": False})
    assert cfg.cameras[0].bbox_noise_px == 3.0 and cfg.cameras[0].lens == "pinhole" and not cfg.noise
    rig = SensorsConfig.model_validate(
        {"cameras": ["d435_rgb", {"preset": "qcar_csi_front", "yaw_rad": 3.0}]}
    )
    assert [c.name for c in rig.cameras] == ["d435_rgb", "qcar_csi_front"] and rig.cameras[1].yaw_rad == 3.0
    assert SensorsConfig.model_validate(rig.model_dump(mode="json")) == rig
    assert V2VConfig.model_validate({"channel": {"loss": 0.1}}).channel.loss == 0.1


def test_config_names_are_the_registered_implementations() -> None:
    """The config's Literal fields (validated at load, without the implementations) and the registries
    the channel looks the names up in list the same names."""
    from typing import get_args

    assert get_args(PathLossConfig.model_fields["curve"].annotation) == DELIVERY_CURVES.names()
    assert set(get_args(V2VConfig.model_fields["extrapolation"].annotation)) == set(EXTRAPOLATIONS.names())


BUILDING = Footprints.from_polygons([[(-4.0, -4.0), (-0.6, -4.0), (-0.6, -0.6), (-4.0, -0.6)]])


def _crossing(
    sensors: SensorsConfig, v2v: V2VConfig, seed: int = 0, seconds: float = 7.0
) -> tuple[list[dict[str, object]], dict[str, bool]]:
    """Ego drives east along y = 0 from x = -6 at 1 m/s, target north along x = 0 from y = -7 at 0.8 m/s;
    the building's corner at (-0.6, -0.6) hides each from the other until late. 37 Hz steps, every 5th
    a frame."""
    ss = np.random.SeedSequence(seed).spawn(2)
    pipe = SensorPipeline(
        sensors, v2v, BUILDING, ["ego", "tgt"], np.random.default_rng(ss[0]), np.random.default_rng(ss[1])
    )
    dt = 1.0 / 37.0
    rows: list[dict[str, object]] = []
    for step in range(int(seconds / dt)):
        t = step * dt
        snap = Snapshot.build(
            t,
            ["ego", "tgt"],
            [-6.0 + 1.0 * t, 0.0],
            [0.0, -7.0 + 0.8 * t],
            [0.0, math.pi / 2],
            [1.0, 0.8],
            [L, L],
            [W, W],
            [H, H],
        )
        pipe.on_sim_step(snap)
        if step % 5 == 0:
            rows += pipe.on_frame(snap, step // 5)
    return rows, pipe.equipped


def _angle_err_deg(a: object, b: object) -> float:
    return abs(math.degrees(math.remainder(float(a) - float(b), 2 * math.pi)))  # type: ignore[arg-type]


def test_noise_off_fused_features_match_ground_truth() -> None:
    rows, _ = _crossing(SensorsConfig(noise=False), V2VConfig())
    assert list(rows[0]) == list(ROW_KEYS)  # the keys in column order
    modes = {r["mode"] for r in rows}
    assert {"ego", "coop"} <= modes
    checked = {"ego": 0, "coop": 0}
    for r in rows:
        if r["mode"] == "none":
            continue
        checked[str(r["mode"])] += 1
        assert abs(float(r["d_m"]) - float(r["gt_d_m"])) < 0.03, r  # type: ignore[arg-type]
        assert _angle_err_deg(r["theta_rad"], r["gt_theta_rad"]) < 1.0, r
        gv = float(r["gt_v_mps"])  # type: ignore[arg-type]
        if math.isfinite(float(r["psi_rad"])) and gv > 0.3:  # type: ignore[arg-type]
            assert _angle_err_deg(r["psi_rad"], r["gt_psi_rad"]) < 5.0, r
            assert abs(float(r["v_mps"]) - gv) / gv < 0.05, r  # type: ignore[arg-type]
    assert checked["ego"] >= 3 and checked["coop"] >= 10
    coop_rows = [r for r in rows if r["mode"] == "coop"]
    assert all(float(r["v2v_age_s"]) <= 0.1 + 1e-9 for r in coop_rows)  # type: ignore[arg-type]


def test_penetration_zero_never_coop() -> None:
    rows, equipped = _crossing(SensorsConfig(noise=False), V2VConfig(penetration=0.0))
    assert not any(equipped.values())
    assert all(r["mode"] != "coop" and not r["v2v_equipped"] for r in rows)
    assert {r["mode"] for r in rows} >= {"none"}


def test_same_seed_same_observations_and_noise_changes_them() -> None:
    sensors, v2v = SensorsConfig(), V2VConfig(channel=REALISTIC, penetration=0.5)
    a, ea = _crossing(sensors, v2v, seed=3, seconds=3.0)
    b, eb = _crossing(sensors, v2v, seed=3, seconds=3.0)
    c, _ = _crossing(SensorsConfig(noise=False), v2v, seed=3, seconds=3.0)
    assert ea == eb
    labels = ("ego_id", "target_id", "mode", "cam_status", "lidar_status")
    key = [k for k in ROW_KEYS if k not in labels]
    for ra, rb in zip(a, b, strict=True):
        assert all(ra[k] == rb[k] for k in labels)
        np.testing.assert_array_equal(
            np.array([ra[k] for k in key], dtype=float), np.array([rb[k] for k in key], dtype=float)
        )
    assert len(a) == len(c)


def _turning_target(t: float) -> tuple[float, float, float]:
    """Target behind the ego (outside the camera's view): north along x = -2 at 3 m/s for 1 s, then a
    left quarter circle of radius 0.5 m about (-2.5, 1), then west. Pose (x, y, heading)."""
    v, r = 3.0, 0.5
    if t <= 1.0:
        return -2.0, -2.0 + v * t, math.pi / 2
    a = v * (t - 1.0) / r
    if a <= math.pi / 2:
        return -2.5 + r * math.cos(a), 1.0 + r * math.sin(a), math.pi / 2 + a
    s = v * (t - 1.0) - r * math.pi / 2
    return -2.5 - s, 1.5, math.pi


def _coop_errors(v2v: V2VConfig, noise: bool = False) -> list[tuple[float, float]]:
    """(age_s, position error m) of every coop frame while the target drives ``_turning_target``
    (``noise`` on keeps a realistic channel realistic; the target is never in the camera's view)."""
    ss = np.random.SeedSequence(1).spawn(2)
    pipe = SensorPipeline(
        SensorsConfig(noise=noise), v2v, Footprints(), ["ego", "tgt"], *(np.random.default_rng(s) for s in ss)
    )
    dt = 0.027
    out = []
    for step in range(int(1.8 / dt)):
        t = step * dt
        x, y, h = _turning_target(t)
        snap = Snapshot.build(
            t, ["ego", "tgt"], [0.0, x], [0.0, y], [0.0, h], [0.0, 3.0], [L] * 2, [W] * 2, [H] * 2
        )
        pipe.on_sim_step(snap)
        if step % 5 == 0:
            row = next(r for r in pipe.on_frame(snap, step // 5) if r["ego_id"] == "ego")
            assert row["mode"] != "ego"
            if row["mode"] != "coop":  # before the first message (asynchronous schedule only)
                continue
            b = np.array(
                [
                    [float(row[f"{p}d_m"]) * math.cos(float(row[f"{p}theta_rad"])) for p in ("", "gt_")],  # type: ignore[arg-type]
                    [float(row[f"{p}d_m"]) * math.sin(float(row[f"{p}theta_rad"])) for p in ("", "gt_")],  # type: ignore[arg-type]
                ]
            )
            out.append((float(row["v2v_age_s"]), float(np.hypot(*(b[:, 0] - b[:, 1])))))  # type: ignore[arg-type]
    return out


def test_ideal_channel_is_frame_synchronous_and_exact_on_a_turn() -> None:
    # regression: the ideal channel used the 10 Hz asynchronous schedule, so noise-off coop frames of
    # a target entering a turn were centimetres off; it now carries each frame's own state
    ideal = _coop_errors(V2VConfig())
    assert len(ideal) == 14
    assert all(age == 0.0 for age, _ in ideal)
    assert max(err for _, err in ideal) < 1e-9
    # the realistic channel with every impairment off keeps the asynchronous 10 Hz schedule (sensor
    # noise on, else the channel counts as ideal; it does not touch the V2V features)
    off = ChannelConfig.model_validate(
        {"model": "realistic", "path_loss": {"enabled": False}, "shadowing": {"enabled": False}}
        | {"latency": {"enabled": False}}
    )
    periodic = _coop_errors(V2VConfig(channel=off), noise=True)
    assert max(age for age, _ in periodic) > 0.05
    assert max(err for _, err in periodic) > 0.01  # centimetres off around the turn


def _passing_target(hold_s: float | None) -> list[dict[str, object]]:
    """Ego parked at the origin facing +x; target driving west along y = 1 at 2 m/s from x = 1.5, so it
    leaves the front camera's 160 deg field of view (bearing past 80 deg) while the 360 deg LiDAR keeps
    seeing it. Noise off, V2V off, frames every 0.1 s for 1.6 s."""
    fusion = {} if hold_s is None else {"camera_hold_s": hold_s}
    sensors = SensorsConfig.model_validate({"noise": False, "fusion": fusion})
    ss = np.random.SeedSequence(0).spawn(2)
    pipe = SensorPipeline(
        sensors,
        V2VConfig(penetration=0.0),
        Footprints.from_polygons([]),
        ["ego", "tgt"],
        np.random.default_rng(ss[0]),
        np.random.default_rng(ss[1]),
    )
    rows: list[dict[str, object]] = []
    for frame in range(17):
        t = 0.1 * frame
        snap = Snapshot.build(
            t,
            ["ego", "tgt"],
            [0.0, 1.5 - 2.0 * t],
            [0.0, 1.0],
            [0.0, math.pi],
            [0.0, 2.0],
            [L, L],
            [W, W],
            [H, H],
        )
        rows += [r for r in pipe.on_frame(snap, frame) if r["ego_id"] == "ego"]
    return rows


def test_camera_confirmed_track_is_held_on_lidar_through_camera_misses() -> None:
    """Track maintenance (sensors.fusion.camera_hold_s): after the camera loses a confirmed target, the
    LiDAR cluster at its predicted position keeps the track in ``ego`` mode, with exact features, for
    camera_hold_s; then the track drops to ``none``. With 0 (the paper's per-frame rule) every camera miss
    is ``none``. Regression: before the hold, a far target the camera found on half the frames gave a
    relative speed on a quarter of them (paper_occlusion reference twins: ego mode on 68 % of the frames
    after first sight although LiDAR saw the target on all)."""
    rows = _passing_target(None)
    seen = [r["cam_detected"] for r in rows]
    assert seen[0] and not all(seen)
    last_cam = max(n for n, s in enumerate(seen) if s)
    assert all(not s for s in seen[last_cam + 1 :])  # lost for good once past the field of view
    assert all(r["lidar_status"] == "detected" for r in rows)
    for n, r in enumerate(rows):
        held = n > last_cam and 0.1 * (n - last_cam) <= 1.0 + 1e-9
        if seen[n] or held:
            assert r["mode"] == "ego", (n, r)
            assert r["associated"] == seen[n]
            assert abs(float(r["d_m"]) - float(r["gt_d_m"])) < 0.03, r  # type: ignore[arg-type]
            assert _angle_err_deg(r["theta_rad"], r["gt_theta_rad"]) < 1.0, r
            if n > 0 and math.isfinite(float(r["v_mps"])):  # type: ignore[arg-type]
                assert abs(float(r["v_mps"]) - float(r["gt_v_mps"])) / float(r["gt_v_mps"]) < 0.05, r  # type: ignore[arg-type]
        else:
            assert r["mode"] == "none", (n, r)
    assert sum(1 for n in range(last_cam + 1, len(rows)) if rows[n]["mode"] == "ego") == 10
    strict = _passing_target(0.0)
    assert [r["mode"] == "ego" for r in strict] == [bool(s) for s in seen]
