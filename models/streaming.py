"""Online scoring: one frame at a time for many live (ego, target) tracks, O(1) work per frame.

:class:`StreamingScorer` keeps, per track, the last observed value of each held channel and the net's
state (LSTM/GRU hidden state, TCN per-conv input rings); a step is one batched call over the tracks
that received a frame. Outputs equal :func:`models.scoring.score_tracks` within float tolerance.

Two paths share one state. When every slot steps, in slot order (all capacity tracks live), the net's
:class:`~models.nets.Stepper` advances all of them in place on preallocated feature-major buffers (no
allocation, no gather / scatter, inputs normalised straight into its input buffer). Any other step
(a subset of slots) gathers those tracks' canonical state, calls :meth:`CausalNet.step`, and scatters
it back; the state moves between the two forms only when the path changes. The stepper snapshots the
net's weights: build a new scorer after changing them.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np
import torch

from sightline.models.dataset import MODE_CODES, n_held, raw_channels
from sightline.models.nets import State, Stepper
from sightline.models.training import TrainedModel


class StreamingScorer:
    """Batched per-frame scorer over live tracks.

    ``step(keys, d_m, theta_rad, psi_rad, v_mps, mode)`` takes one frame for each listed track (new
    keys open a track) and returns their probabilities (n,); ``end(keys)`` frees finished tracks.
    """

    def __init__(self, model: TrainedModel, capacity: int = 1024) -> None:
        self.model = model
        self.net = model.net.eval()
        self.cfg = model.config.data
        self.n_hold = n_held(self.cfg)
        self.mean = model.normalizer.mean
        self.std = model.normalizer.std
        self.slots: dict[Hashable, int] = {}
        self.free: list[int] = []
        self.capacity = 0
        self.held = np.zeros((0, self.n_hold))
        self._arange = np.zeros(0, dtype=np.int64)
        self.state: State = []
        self._stepper: Stepper | None = None
        self._fast = False  # True: the live state is in self._stepper, not self.state
        self._grow(max(1, capacity))

    def _canonical(self) -> None:
        if self._fast and self._stepper is not None:
            with torch.inference_mode(False), torch.no_grad():
                self.state = self._stepper.export()
        self._fast = False

    def _grow(self, capacity: int) -> None:
        self._canonical()
        extra = capacity - self.capacity
        self.held = np.concatenate([self.held, np.full((extra, self.n_hold), np.nan)])
        fresh = self.net.init_state(extra)
        self.state = (
            fresh if not self.state else [torch.cat([s, f]) for s, f in zip(self.state, fresh, strict=True)]
        )
        self.free.extend(range(capacity - 1, self.capacity - 1, -1))
        self.capacity = capacity
        self._arange = np.arange(capacity)
        self._stepper = self.net.stepper(capacity)
        self._mask = np.zeros((capacity, self.n_hold), dtype=bool)
        c, h = len(self.mean), self.n_hold
        self._x_t = np.zeros((c, capacity))
        self._new_h = np.zeros((h, capacity))
        self._whole: np.ndarray | None = None  # a read-only slots array known to be all slots in order
        self._x_h = self._x_t[:h]
        self._x_rest = self._x_t[h:] if c > h else None
        self._mean_h, self._mean_rest = self.mean[:h, None], self.mean[h:, None]
        self._std_h, self._std_rest = self.std[:h, None], self.std[h:, None]

    def _reset_slots(self, slots: list[int]) -> None:
        idx = torch.tensor(slots, dtype=torch.long)
        with torch.inference_mode():
            if self._fast and self._stepper is not None:
                self._stepper.reset(idx)
                self._x_h[:, slots] = 0.0
            else:
                self._zero(idx)
        self.held[slots] = np.nan

    def _zero(self, idx: torch.Tensor) -> None:
        for s, z in zip(self.state, self.net.init_state(len(idx)), strict=True):
            s.index_copy_(0, idx, z)

    def open(self, keys: Sequence[Hashable]) -> np.ndarray:
        """Slots of ``keys`` (a read-only array), opening fresh tracks for unknown keys."""
        new = [k for k in keys if k not in self.slots]
        if len(new) > len(self.free):
            self._grow(max(2 * self.capacity, self.capacity + len(new) - len(self.free)))
        fresh: list[int] = []
        for k in new:
            slot = self.free.pop()
            self.slots[k] = slot
            fresh.append(slot)
        if fresh:
            self._reset_slots(fresh)
        slots = np.fromiter((self.slots[k] for k in keys), dtype=np.int64, count=len(keys))
        slots.flags.writeable = False
        if len(slots) == self.capacity and bool((slots == self._arange).all()):
            self._whole = slots
        return slots

    def end(self, keys: Sequence[Hashable]) -> None:
        """Close tracks; their slots are reused."""
        for k in keys:
            slot = self.slots.pop(k, None)
            if slot is not None:
                self.free.append(slot)

    def step(
        self,
        keys: Sequence[Hashable],
        d_m: np.ndarray,
        theta_rad: np.ndarray,
        psi_rad: np.ndarray,
        v_mps: np.ndarray,
        mode: Sequence[str] | np.ndarray,
        v2v_age_s: np.ndarray | None = None,
        ego_speed_mps: np.ndarray | None = None,
        v2v_ttc_s: np.ndarray | None = None,
    ) -> np.ndarray:
        """One frame for each of ``keys`` (distinct); arrays (n,), ``mode`` strings or codes;
        ``ego_speed_mps`` needed by models with ``data.ego_speed``, ``v2v_ttc_s`` by those with
        ``data.v2v_ttc``. Returns (n,)."""
        slots = self.open(keys)
        codes = np.asarray(mode)
        if codes.dtype.kind in "UO":
            codes = np.fromiter((MODE_CODES[str(m)] for m in codes), dtype=np.int8, count=len(codes))
        age = np.zeros(len(slots)) if v2v_age_s is None else np.asarray(v2v_age_s)
        raw = raw_channels(
            np.asarray(d_m),
            np.asarray(theta_rad),
            np.asarray(psi_rad),
            np.asarray(v_mps),
            codes,
            age,
            self.cfg,
            None if ego_speed_mps is None else np.asarray(ego_speed_mps),
            None if v2v_ttc_s is None else np.asarray(v2v_ttc_s),
        )
        return self.step_slots(slots, raw)

    def step_slots(self, slots: np.ndarray, raw: np.ndarray) -> np.ndarray:
        """Fast path: ``slots`` (n,) from :meth:`open`, ``raw`` (n, C) unfilled channels
        (:func:`models.dataset.raw_channels`). Returns probabilities (n,)."""
        h = self.n_hold
        whole = slots is self._whole or (len(slots) == self.capacity and bool((slots == self._arange).all()))
        stepper = self._stepper
        if whole and stepper is not None:
            return self._step_all(stepper, raw)
        held = self.held[slots]
        kin = raw[:, :h]
        seen = np.isfinite(kin)
        held = np.where(seen, kin, held)
        self.held[slots] = held
        x = raw.copy()
        x[:, :h] = held
        xn = np.nan_to_num((x - self.mean) / self.std, nan=0.0).astype(np.float32)
        self._canonical()
        with torch.inference_mode():
            if whole:
                logits, self.state = self.net.step(torch.from_numpy(xn), self.state)
            else:
                idx = torch.from_numpy(np.array(slots, dtype=np.int64))
                state = [s.index_select(0, idx) for s in self.state]
                logits, new = self.net.step(torch.from_numpy(xn), state)
                for s, n in zip(self.state, new, strict=True):
                    s.index_copy_(0, idx, n)
            return torch.sigmoid(logits).numpy().astype(np.float64)

    def _step_all(self, stepper: Stepper, raw: np.ndarray) -> np.ndarray:
        """Every slot, in slot order: hold, normalise into the stepper's input, advance in place.

        ``_x_t`` (C, capacity) keeps the *normalised* held values (0 = never observed) while the state
        is in the stepper, so a frame only normalises its new observations: the same
        ``(value - mean) / std`` as the gathered path, computed once per observation."""
        h = self.n_hold
        x_h = self._x_h
        if not self._fast:
            with torch.no_grad():
                stepper.load(self.state)
            self.state = []
            self._fast = True
            np.subtract(self.held.T, self._mean_h, out=x_h)
            np.divide(x_h, self._std_h, out=x_h)
            np.copyto(x_h, 0.0, where=np.isnan(x_h))
        kin = raw[:, :h]
        mask = self._mask
        np.isfinite(kin, out=mask)
        np.copyto(self.held, kin, where=mask)
        new = self._new_h
        np.subtract(kin.T, self._mean_h, out=new)
        np.divide(new, self._std_h, out=new)
        np.copyto(x_h, new, where=mask.T)
        if self._x_rest is not None:
            np.subtract(raw[:, h:].T, self._mean_rest, out=self._x_rest)
            np.divide(self._x_rest, self._std_rest, out=self._x_rest)
            np.copyto(self._x_rest, 0.0, where=np.isnan(self._x_rest))  # as nan_to_num, gathered path
        np.copyto(stepper.input(), self._x_t, casting="same_kind")
        with torch.inference_mode():
            logits = stepper.step().sigmoid_()
        return logits.numpy()[0].astype(np.float64)
