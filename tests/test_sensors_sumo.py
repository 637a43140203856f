"""Real-SUMO checks of the sensor layer (issue 3) on a small noise-off cross4 batch.

With ``sensors.noise=false`` every ``ego`` and every ``coop`` frame must match the ground truth within
3 cm / 1 deg in ``d_m`` / ``theta_rad`` and within 5 deg / 5 % in ``psi_rad`` / ``v_mps`` once
``gt_v_mps > 0.3``, turning targets included: noise off means the ideal V2V channel, whose messages
carry each perception frame's own state (the paper's abstraction, see :mod:`sensors.v2v`). Regression:
with the 10 Hz asynchronous schedule under noise off, up to 3 in 1,000 coop frames of turning targets
missed (a message up to 0.1 s old cannot know the turn began).

Exclusion, physically ill-posed: the collision frame of a collision run (``frame == collision_frame``):
the two boxes overlap there, so the target's body centre may be inside the ego's own outline.

Occlusion: on pairs a building hides (the camera detects the target later with buildings than
without), ``coop`` frames come before the first ``ego`` frame, and the twin simulated with
``occlusion.enabled=false`` (same seed, so the same trajectories) sees the target no later on every
pair and strictly earlier on at least one.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
import pytest

from sightline.cosim.config import load_simulate_config
from sightline.cosim.networks import load_network, resolve_network
from sightline.cosim.runner import simulate

pytestmark = pytest.mark.sumo

N_RUNS = 30
SEED = 2
D_TOL_M = 0.03
THETA_TOL_RAD = math.radians(1.0)
PSI_TOL_RAD = math.radians(5.0)
V_TOL_FRAC = 0.05
MOVING_MPS = 0.3
TURN_RAD = math.radians(0.1)


def _wrap(a: Any) -> Any:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _simulate(*sets: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    cfg = load_simulate_config(None, ["sensors.noise=false", *sets])
    runs, frames = simulate(resolve_network("cross4"), cfg, N_RUNS, seed=SEED, workers=1, sensing=True)
    r, f = pd.DataFrame(runs), pd.DataFrame(frames)
    assert (r["status"] == "ok").all()
    f = f.merge(r[["run_id", "collision_frame"]], on="run_id").sort_values(
        ["run_id", "ego_id", "target_id", "frame"]
    )
    return r, f.reset_index(drop=True)


@pytest.fixture(scope="module")
def occluded() -> tuple[pd.DataFrame, pd.DataFrame]:
    return _simulate()


@pytest.fixture(scope="module")
def open_twin() -> tuple[pd.DataFrame, pd.DataFrame]:
    return _simulate("occlusion.enabled=false")


def _errors(f: pd.DataFrame) -> pd.DataFrame:
    """Error columns per frame; rows of the collision frame itself are dropped (boxes overlap). The
    previous frame of a pair is the previous row of (run, ego), so shifts are taken before dropping."""
    f = f.copy()
    f["e_d"] = (f["d_m"] - f["gt_d_m"]).abs()
    f["e_theta"] = _wrap(f["theta_rad"] - f["gt_theta_rad"]).abs()
    f["e_psi"] = _wrap(f["psi_rad"] - f["gt_psi_rad"]).abs()
    f["e_v"] = (f["v_mps"] - f["gt_v_mps"]).abs() / f["gt_v_mps"]
    f["moving"] = f["gt_v_mps"] > MOVING_MPS
    pos_ok = (f["e_d"] <= D_TOL_M) & (f["e_theta"] <= THETA_TOL_RAD)
    motion_ok = (f["e_psi"] <= PSI_TOL_RAD) & (f["e_v"] <= V_TOL_FRAC)  # NaN compares False
    f["ok"] = pos_ok & (motion_ok | ~f["moving"])
    g = f.groupby(["run_id", "ego_id", "target_id"])["tgt_heading_rad"]
    turn1 = _wrap(f["tgt_heading_rad"] - g.shift(1)).abs()
    turn2 = _wrap(g.shift(1) - g.shift(2)).abs()
    f["turning"] = np.fmax(turn1, turn2).fillna(0.0) > TURN_RAD
    return f[f["frame"] != f["collision_frame"]]


def _report(bad: pd.DataFrame) -> str:
    cols = ["run_id", "frame", "ego_id", "mode", "gt_d_m", "e_d", "e_theta", "e_psi", "e_v", "gt_v_mps"]
    return bad[cols].head(20).to_string()


def test_ego_frames_match_ground_truth(occluded: tuple[pd.DataFrame, pd.DataFrame]) -> None:
    f = _errors(occluded[1])
    ego = f[f["mode"] == "ego"]
    assert len(ego) >= 100
    assert ego.loc[ego["moving"], "psi_rad"].notna().all()
    bad = ego[~ego["ok"]]
    assert bad.empty, _report(bad)


def test_coop_frames_match_ground_truth(occluded: tuple[pd.DataFrame, pd.DataFrame]) -> None:
    f = _errors(occluded[1])
    coop = f[f["mode"] == "coop"]
    assert len(coop) >= 500
    assert int(coop["turning"].sum()) >= 100  # turning targets are part of the check
    assert (coop["v2v_age_s"] == 0.0).all()
    # psi / v exist on every coop frame but a track's first
    assert coop.loc[coop["moving"] & (coop["frame"] > 0), "psi_rad"].notna().all()
    bad = coop[~coop["ok"]]
    assert bad.empty, _report(bad)


def test_no_none_with_full_penetration(occluded: tuple[pd.DataFrame, pd.DataFrame]) -> None:
    f = occluded[1]
    # penetration 1 and the ideal channel: every frame holds a message of its own time
    assert (f["mode"] != "none").all()
    assert f["v2v_received"].all()


def _first_ego(f: pd.DataFrame) -> pd.Series:
    return f[f["mode"] == "ego"].groupby(["run_id", "ego_id", "target_id"])["frame"].min()


def test_occlusion_delays_ego_sensing(
    occluded: tuple[pd.DataFrame, pd.DataFrame], open_twin: tuple[pd.DataFrame, pd.DataFrame]
) -> None:
    runs, f = occluded
    runs_open, f_open = open_twin
    assert runs["occlusion_enabled"].all() and not runs_open["occlusion_enabled"].any()
    # same trajectories
    key = ["run_id", "frame", "ego_id", "target_id"]
    m = f[[*key, "gt_d_m"]].merge(f_open[[*key, "gt_d_m"]], on=key, suffixes=("", "_open"))
    assert len(m) == len(f) == len(f_open)
    assert np.allclose(m["gt_d_m"], m["gt_d_m_open"])

    # pairs a building hides: without buildings the camera detects the target earlier
    k = ["run_id", "ego_id", "target_id"]
    cam = f[f["cam_detected"].astype(bool)].groupby(k)["frame"].min()
    cam_open = f_open[f_open["cam_detected"].astype(bool)].groupby(k)["frame"].min()
    hidden = [p for p in cam_open.index if p not in cam.index or cam[p] > cam_open[p]]
    fp = load_network(resolve_network("cross4")).footprints
    at = f.set_index([*k, "frame"]).loc[[(*p, int(cam_open[p])) for p in hidden]]
    # ... because a building is in the way (the centre-to-centre sight line crosses a footprint)
    assert (
        fp.blocked(at[["ego_x_m", "ego_y_m"]].to_numpy(), at[["tgt_x_m", "tgt_y_m"]].to_numpy()).mean() > 0.5
    )

    first, first_open = _first_ego(f), _first_ego(f_open)
    late = [p for p in hidden if p in first.index and first[p] >= 2]
    assert late
    for p in late:
        pair = f[(f["run_id"] == p[0]) & (f["ego_id"] == p[1]) & (f["target_id"] == p[2])]
        assert (pair.loc[pair["frame"] < first[p], "mode"] == "coop").any(), p

    # the twin without buildings sees every target no later, and some strictly earlier
    assert set(first.index) <= set(first_open.index)
    both = first_open.loc[first.index]
    assert (both <= first).all()
    assert (both < first).any()
