"""Causality, streaming equivalence, per-step vs prefix training, overfitting (models.nets)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sightline.core.qcar import QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.models.config import build_config
from sightline.models.dataset import Batch, Normalizer, build_tracks, make_batch
from sightline.models.nets import REGISTRY, build_net
from sightline.models.scoring import score_tracks
from sightline.models.streaming import StreamingScorer
from sightline.models.tables import validate_tables
from sightline.models.training import TrainedModel, prefix_loss, seeded
from tests.synthetic import synthetic_tables

NETS = ("lstm", "gru", "tcn")
SMALL = ["data.angles=raw", "model.hidden=8", "model.channels=8", "model.levels=2", "model.layers=2"]


def _net(name: str, seed: int = 0, extra: list[str] | None = None) -> tuple[torch.nn.Module, object]:
    cfg = build_config(sets=[f"model.name={name}", *SMALL, *(extra or [])])
    with seeded(seed):
        return build_net(cfg.model, cfg.data).eval(), cfg


@pytest.mark.parametrize("name", [*NETS, "ttc"])
def test_output_at_t_ignores_the_future(name: str) -> None:
    from sightline.models.dataset import n_channels

    net, cfg = _net(name)
    c = n_channels(cfg.data)  # type: ignore[attr-defined]
    x = torch.randn(3, 12, c, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        base = net(x)
        for t in range(11):
            y = x.clone()
            y[:, t + 1 :] += 5.0 * torch.randn(3, 11 - t, c)
            out = net(y)
            assert torch.allclose(out[:, : t + 1], base[:, : t + 1], atol=1e-6)
            if name != "ttc":
                assert not torch.allclose(out[:, t + 1 :], base[:, t + 1 :])


def test_registry_lists_valid_names() -> None:
    from sightline.models.errors import TrainConfigError

    assert set(NETS) | {"ttc"} <= set(REGISTRY)
    with pytest.raises(TrainConfigError, match="valid: gru, lstm, tcn, ttc"):
        build_config(sets=["model.name=transformer"])


@pytest.mark.parametrize("name", [*NETS, "ttc"])
@pytest.mark.parametrize("extra", [[], ["data.mode_onehot=true", "data.angles=sincos"]])
def test_streaming_equals_full_sequence(name: str, extra: list[str]) -> None:
    runs, frames = synthetic_tables(6, seed=3, occlusion=True, dropout=0.2, n_frames=25)
    net, cfg = _net(name, extra=extra)
    data = validate_tables(runs, frames)
    tracks = build_tracks(data, cfg.data)  # type: ignore[attr-defined]
    rng = np.random.default_rng(0)
    norm = Normalizer(
        mean=rng.normal(size=tracks.held.shape[1]), std=rng.uniform(0.5, 2, tracks.held.shape[1])
    )
    tm = TrainedModel(config=cfg, net=net, normalizer=norm, fingerprint="x")  # type: ignore[arg-type]
    full = score_tracks(net, tracks, norm)  # type: ignore[arg-type]
    scorer = StreamingScorer(tm, capacity=2)
    got = np.full(len(full), np.nan)
    frames = frames.sort_values(["run_id", "ego_id", "target_id", "frame"]).reset_index(drop=True)
    key = list(zip(full["run_id"], full["ego_id"], full["target_id"], strict=True))
    pos = {(k, f): i for i, (k, f) in enumerate(zip(key, full["frame"], strict=True))}
    for (_run, _frame), g in frames.groupby(["run_id", "frame"], sort=True):
        keys = list(zip(g["run_id"], g["ego_id"], g["target_id"], strict=True))
        p = scorer.step(
            keys,
            g["d_m"],
            g["theta_rad"],
            g["psi_rad"],
            g["v_mps"],
            g["mode"].to_numpy(),
            g["v2v_age_s"],
            g["ego_speed_mps"],
        )
        for k, f, v in zip(keys, g["frame"], p, strict=True):
            got[pos[(k, f)]] = v
        last = g["frame"].max() == frames.loc[frames["run_id"] == _run, "frame"].max()
        if last:
            scorer.end(keys)
    np.testing.assert_allclose(got, full["probability"].to_numpy(), atol=1e-5)


def _prefix_batch(batch: Batch, b: int, t: int) -> Batch:
    sl = slice(b, b + 1)
    return Batch(
        x=batch.x[sl, : t + 1],
        y=batch.y[sl, : t + 1],
        mask=torch.zeros(1, t + 1).index_fill_(1, torch.tensor([t]), 1.0),
        valid=batch.valid[sl, : t + 1],
        tta_s=batch.tta_s[sl, : t + 1],
        lengths=torch.tensor([t + 1]),
    )


@pytest.mark.parametrize("name", NETS)
@pytest.mark.parametrize("tau", [None, 1.0])
def test_per_step_training_equals_prefix_training(name: str, tau: float | None) -> None:
    runs, frames = synthetic_tables(4, seed=5, n_frames=12)
    net, cfg = _net(name)
    tracks = build_tracks(validate_tables(runs, frames), cfg.data)  # type: ignore[attr-defined]
    norm = Normalizer.fit(tracks.held)
    batch = make_batch(tracks, tracks.offsets[:-1], tracks.offsets[1:], norm)
    loss = prefix_loss(net(batch.x), batch, tau)
    grads = torch.autograd.grad(loss, list(net.parameters()))
    total = torch.zeros(())
    weight = torch.zeros(())
    from sightline.models.training import step_weights

    w_all = step_weights(batch, tau)
    for b in range(batch.x.shape[0]):
        for t in range(int(batch.lengths[b])):
            if batch.mask[b, t] == 0:
                continue
            pb = _prefix_batch(batch, b, t)
            out = net(pb.x)[0, -1]
            w = w_all[b, t]
            total = total + w * torch.nn.functional.binary_cross_entropy_with_logits(out, pb.y[0, -1])
            weight = weight + w
    ref = total / weight
    ref_grads = torch.autograd.grad(ref, list(net.parameters()))
    assert torch.allclose(loss, ref, atol=1e-6)
    for g, r in zip(grads, ref_grads, strict=True):
        assert torch.allclose(g, r, atol=1e-5)


@pytest.mark.parametrize("name", NETS)
def test_overfits_one_small_batch(name: str) -> None:
    net, _ = _net(name, extra=["model.hidden=16", "model.channels=16"])
    g = torch.Generator().manual_seed(0)
    x = torch.randn(8, 10, 4, generator=g)
    y = (torch.arange(8) % 2).float()[:, None].expand(8, 10).contiguous()
    mask = torch.ones(8, 10)
    mask[:, 0] = 0
    batch = Batch(
        x=x,
        y=y,
        mask=mask,
        valid=torch.ones(8, 10),
        tta_s=torch.full((8, 10), float("nan")),
        lengths=torch.full((8,), 10),
    )
    with seeded(0):
        net.train()
        opt = torch.optim.Adam(net.parameters(), lr=1e-2)
        for _ in range(300):
            opt.zero_grad()
            loss = prefix_loss(net(batch.x), batch)
            loss.backward()
            opt.step()
    net.eval()
    with torch.no_grad():
        prob = torch.sigmoid(net(x))[:, 3:]
    assert loss.item() < 0.05
    assert bool(((prob > 0.5).float() == y[:, 3:]).all())


@pytest.mark.parametrize("name", NETS)
@pytest.mark.parametrize("extra", [[], ["model.layers=1", "model.levels=3", "model.kernel_size=2"]])
def test_stepper_equals_full_sequence(name: str, extra: list[str]) -> None:
    net, _ = _net(name, extra=extra)
    x = torch.randn(5, 40, 4, generator=torch.Generator().manual_seed(2))
    stepper = net.stepper(5)  # type: ignore[operator]
    if stepper is None:
        pytest.skip("no in-place stepper")
    with torch.inference_mode():
        full = net(x)
        got = []
        for t in range(40):
            stepper.input()[:] = x[:, t].T.numpy()
            got.append(stepper.step()[0].clone())
            if t == 17:  # canonical state round trip mid-track
                stepper.load(stepper.export())
    torch.testing.assert_close(torch.stack(got, 1), full, atol=1e-5, rtol=0)


def _frame(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    d = rng.uniform(2, 60, n)
    th, ps = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    v = rng.uniform(0, 20, n)
    for a in (d, th, ps, v):
        a[rng.random(n) < 0.3] = np.nan
    mode = rng.choice(np.array(["ego", "coop", "none"]), n)
    return d, th, ps, v, mode, rng.uniform(0, 1, n), rng.uniform(0, 3, n)


@pytest.mark.parametrize("name", [*NETS, "ttc"])
@pytest.mark.parametrize("extra", [[], ["data.mode_onehot=true", "data.message_age=true", "model.layers=1"]])
def test_streaming_fast_path_matches_gathered_path(name: str, extra: list[str]) -> None:
    """All-live steps (in-place stepper), subsets (gather / scatter), resets and growth, vs a scorer
    whose capacity keeps it on the gathered path (itself checked against the full sequence above)."""
    net, cfg = _net(name, extra=extra)
    from sightline.models.dataset import n_channels

    c = n_channels(cfg.data)  # type: ignore[attr-defined]
    rng = np.random.default_rng(4)
    norm = Normalizer(mean=rng.normal(size=c), std=rng.uniform(0.5, 2, c))
    tm = TrainedModel(config=cfg, net=net, normalizer=norm, fingerprint="x")  # type: ignore[arg-type]
    fast, slow = StreamingScorer(tm, capacity=4), StreamingScorer(tm, capacity=64)
    live = ["k0", "k1", "k2", "k3"]
    for t in range(40):
        keys = list(live)
        if t == 10:
            keys = ["k0", "k1"]
        if t == 15:
            for s in (fast, slow):
                s.end(["k2"])
            live[2] = "k4"
            keys = list(live)
        if t == 30:
            live.append("k5")
            keys = list(live)
        args = _frame(rng, len(keys))
        np.testing.assert_allclose(fast.step(keys, *args), slow.step(keys, *args), atol=1e-5, rtol=0)
        if t == 12 and net.stepper(1) is not None:  # type: ignore[operator]
            assert fast._fast


@pytest.mark.parametrize("name", NETS)
def test_bench_scoring_runs_and_agrees(name: str) -> None:
    from sightline.models.bench import bench_scoring

    r = bench_scoring(name, n_tracks=8, n_frames=12, prefix_tracks=4, repeats=1)
    assert r["max_abs_diff"] < 1e-5
    assert r["speedup"] > 0 and r["pair_steps_per_s"] > 0


L_M, W_M = QCAR_LENGTH_M, QCAR_WIDTH_M


@pytest.mark.parametrize(
    ("px", "py", "ux", "uy", "heading", "expected"),
    [
        (5.0, 0.0, -1.0, 0.0, np.pi, 5.0 - L_M),  # head-on: touch when the centres are a length apart
        (2.0, 2.0, -1.0, -1.0, -np.pi / 2, 2.0 - (L_M + W_M) / 2),  # perpendicular crossing
        (3.0, 0.34, -2.0, 0.0, np.pi, np.inf),  # passing in the adjacent lane (0.34 m apart)
        (0.3, 0.0, 1.0, 0.0, 0.0, 0.0),  # overlapping now
        (2.0, 0.0, 1.0, 0.0, 0.0, np.inf),  # pulling away
        (2.0, 0.0, 0.0, 0.0, 0.0, np.inf),  # no relative motion, apart
    ],
)
def test_box_time_to_collision_analytic(
    px: float, py: float, ux: float, uy: float, heading: float, expected: float
) -> None:
    from sightline.models.nets import box_time_to_collision

    t = box_time_to_collision(
        *(torch.tensor([v], dtype=torch.float64) for v in (px, py, ux, uy, heading)), L_M, W_M
    )
    assert float(t[0]) == pytest.approx(expected, abs=1e-9)


def test_ttc_baseline_reads_the_perceived_crossing() -> None:
    """From eq. (11) features and the ego's speed: ego at 1 m/s along +x, target 2 m ahead and 2 m to
    the left driving across at 1 m/s; both would reach the crossing point in 2 s, so the boxes touch
    (L + W) / 2 m of relative travel earlier, along the diagonal."""
    from sightline.models.dataset import Normalizer, n_channels, raw_channels

    net, cfg = _net("ttc", extra=["data.angles=sincos"])
    data_cfg = cfg.data  # type: ignore[attr-defined]
    assert data_cfg.ego_speed  # on by default for ttc
    rel = np.array([-1.0, -1.0])  # target over ground (0, -1) minus the ego's (1, 0)
    d, theta = np.hypot(2.0, 2.0), -np.arctan2(2.0, 2.0)  # theta positive to the right
    psi, v = -np.arctan2(rel[1], rel[0]), np.hypot(*rel)
    one = np.array
    raw = raw_channels(
        one([d]), one([theta]), one([psi]), one([v]), one([0]), one([0.0]), data_cfg, one([1.0])
    )
    c = n_channels(data_cfg)
    norm = Normalizer(mean=np.zeros(c), std=np.ones(c))
    x = torch.from_numpy(norm.apply(raw)).double()
    net.double()  # type: ignore[attr-defined]
    expected = 2.0 - (L_M + W_M) / 2 / 1.0
    assert float(net.time_to_conflict(x)[0]) == pytest.approx(expected, abs=1e-6)  # type: ignore[operator]


def test_ttc_baseline_uses_the_v2v_intent_ttc_where_a_message_gave_it() -> None:
    """With ``data.v2v_ttc`` the baseline's TTC is the message's TTC along both routes (1.5 s), the
    cap where the message predicts no collision, and the perceived box TTC (the crossing of the test
    above) on a frame without a message."""
    from sightline.models.dataset import Normalizer, n_channels, raw_channels
    from sightline.models.nets import TTC_CAP_S

    net, cfg = _net("ttc", extra=["data.angles=sincos", "data.v2v_ttc=true"])
    data_cfg = cfg.data  # type: ignore[attr-defined]
    rel = np.array([-1.0, -1.0])
    d, theta = np.hypot(2.0, 2.0), -np.arctan2(2.0, 2.0)
    psi, v = -np.arctan2(rel[1], rel[0]), np.hypot(*rel)
    n = 3
    raw = raw_channels(
        np.full(n, d),
        np.full(n, theta),
        np.full(n, psi),
        np.full(n, v),
        np.zeros(n, dtype=np.int8),
        np.zeros(n),
        data_cfg,
        np.ones(n),
        np.array([1.5, np.inf, np.nan]),
    )
    c = n_channels(data_cfg)
    x = torch.from_numpy(Normalizer(mean=np.zeros(c), std=np.ones(c)).apply(raw)).double()
    net.double()  # type: ignore[attr-defined]
    got = net.time_to_conflict(x).numpy()  # type: ignore[operator]
    np.testing.assert_allclose(got, [1.5, TTC_CAP_S, 2.0 - (L_M + W_M) / 2], atol=1e-6)


def test_ttc_needs_the_ego_speed() -> None:
    from sightline.models.errors import TrainConfigError

    with pytest.raises(TrainConfigError, match=r"data\.ego_speed"):
        build_config(sets=["model.name=ttc", "data.ego_speed=false"])
    assert not build_config(sets=["model.name=lstm"]).data.ego_speed


def test_v2v_intent_channels_invert_the_ttc_and_mark_the_messages() -> None:
    """``data.v2v_ttc``: NaN (no message) -> 0 Hz, unknown; ``inf`` (a message, no collision
    predicted) -> 0 Hz, known; 2 s -> 0.5 Hz; 0 s (inside the area) -> the cap. The two channels come
    before the ego's speed, which stays the last channel (the ``ttc`` baseline reads it there)."""
    import pandas as pd

    from sightline.models.dataset import INV_TTC_CAP_HZ, channel_names, frame_inputs, raw_channels
    from sightline.models.errors import DataTableError

    cfg = build_config(sets=["data.v2v_ttc=true", "data.ego_speed=true", "data.angles=raw"]).data
    assert channel_names(cfg)[-3:] == ["v2v_inv_ttc_hz", "v2v_ttc_known", "ego_speed_mps"]
    ttc = np.array([np.nan, np.inf, 2.0, 0.0])
    z = np.zeros(4)
    raw = raw_channels(z + 1.0, z, z, z, np.zeros(4, dtype=np.int8), z, cfg, z + 0.5, ttc)
    np.testing.assert_array_equal(raw[:, -3], [0.0, 0.0, 0.5, INV_TTC_CAP_HZ])
    np.testing.assert_array_equal(raw[:, -2], [0.0, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(raw[:, -1], z + 0.5)
    frames = pd.DataFrame(dict.fromkeys(("d_m", "theta_rad", "psi_rad", "v_mps", "ego_speed_mps"), z))
    frames["mode"] = "ego"
    with pytest.raises(DataTableError, match=r"v2v_ttc_s.*data\.v2v_ttc"):
        frame_inputs(frames, cfg)


def test_seeded_is_deterministic_without_loading_inductor() -> None:
    """Regression: ``torch.use_deterministic_algorithms`` imports ``torch._inductor`` (3 s and more in
    every training process); ``seeded`` sets the same switch without it, and restores it after."""
    import subprocess
    import sys

    code = (
        "import sys, torch\n"
        "from sightline.models.training import seeded\n"
        "with seeded(0):\n"
        "    assert torch.are_deterministic_algorithms_enabled()\n"
        "assert not torch.are_deterministic_algorithms_enabled()\n"
        "assert 'torch._inductor' not in sys.modules\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


def test_seeded_does_not_fill_new_tensors_with_nan() -> None:
    """Deterministic mode fills every uninitialised tensor with NaN (a fifth of an LSTM epoch in
    oneDNN's workspaces); ``seeded`` turns that off inside and puts the caller's setting back after."""
    fill = torch.utils.deterministic.fill_uninitialized_memory
    try:
        for before in (True, False):
            torch.utils.deterministic.fill_uninitialized_memory = before
            with seeded(0):
                assert torch.are_deterministic_algorithms_enabled()
                assert not torch.utils.deterministic.fill_uninitialized_memory
            assert torch.utils.deterministic.fill_uninitialized_memory is before
    finally:
        torch.utils.deterministic.fill_uninitialized_memory = fill


@pytest.mark.parametrize("name", [*NETS, "ttc"])
def test_forward_by_length_gives_the_padded_batch_logits(name: str) -> None:
    """The validation loss is computed on length-sorted chunks cut to their longest sequence: every
    real step's logit, and so the masked loss, is the one of the whole padded batch (to float rounding:
    a batch of other rows may round a GEMM differently, by an ulp at most)."""
    from sightline.models.dataset import n_channels
    from sightline.models.training import forward_by_length

    net, cfg = _net(name)
    g = torch.Generator().manual_seed(3)
    n, t = 37, 21
    lengths = torch.randint(2, t + 1, (n,), generator=g)
    lengths[5] = t
    valid = (torch.arange(t)[None] < lengths[:, None]).float()
    x = torch.randn(n, t, n_channels(cfg.data), generator=g) * valid[..., None]  # type: ignore[attr-defined]
    y = (torch.rand(n, 1, generator=g) > 0.5).float().expand(n, t) * valid
    batch = Batch(x=x, y=y, mask=valid, valid=valid, tta_s=torch.full((n, t), float("nan")), lengths=lengths)
    with torch.no_grad():
        whole = net(x)
        chunked = forward_by_length(net, batch, chunk=8)
    real = valid > 0
    assert torch.allclose(chunked[real], whole[real], rtol=0, atol=1e-6)
    assert bool(torch.isfinite(chunked).all())
    assert prefix_loss(chunked, batch).item() == pytest.approx(prefix_loss(whole, batch).item(), rel=1e-6)


@pytest.mark.parametrize("batching", ["random", "length"])
def test_epoch_batches_cover_every_sequence_once_and_are_seeded(batching: str) -> None:
    from sightline.models.training import epoch_batches

    lengths = np.random.default_rng(0).integers(2, 40, 203)
    a = epoch_batches(lengths, 16, batching, np.random.default_rng(5))
    b = epoch_batches(lengths, 16, batching, np.random.default_rng(5))
    assert all(np.array_equal(p, q) for p, q in zip(a, b, strict=True))
    assert sorted(np.concatenate(a).tolist()) == list(range(203)) and len(a) == 13
    spans = [int(lengths[i].max() - lengths[i].min()) for i in a]
    padded = sum(int(lengths[i].max()) * len(i) for i in a)
    if batching == "length":  # batches of similar lengths, in a shuffled order
        assert max(spans) <= 6 and padded < 1.1 * lengths.sum()
        assert [int(lengths[i].min()) for i in a] != sorted(int(lengths[i].min()) for i in a)
    else:
        assert max(spans) > 30 and padded > 1.5 * lengths.sum()


@pytest.mark.parametrize(("kind", "expected"), [("lstm", "length"), ("gru", "length"), ("tcn", "random")])
def test_recurrent_batching_sorts_by_length_for_the_recurrent_nets_only(kind: str, expected: str) -> None:
    from sightline.models.config import build_config
    from sightline.models.training import batching_of

    cfg = build_config({"model": {"name": kind}, "train": {"batching": "recurrent"}})
    assert batching_of(cfg) == expected
    for fixed in ("random", "length"):
        assert batching_of(build_config({"model": {"name": kind}, "train": {"batching": fixed}})) == fixed
