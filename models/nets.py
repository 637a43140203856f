"""Causal sequence models behind one registry: ``lstm``, ``gru``, ``tcn`` and the physics ``ttc`` baseline.

Every net maps normalised inputs ``x`` (B, T, C) to logits (B, T) where output t depends only on
x_1..x_t (so right-padding never changes real steps), and can advance one frame at a time with
:meth:`CausalNet.step` on a per-track state whose tensors all have the track as dim 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import cast

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn import functional as fn

from sightline.models.config import DataConfig, ModelConfig, ModelKind, check_model_name
from sightline.models.errors import TrainConfigError

State = list[Tensor]


class CausalNet(nn.Module):
    """Base class. ``trainable``: fitted by gradient descent (``False`` for the TTC baseline)."""

    trainable: bool = True

    def forward(self, x: Tensor) -> Tensor:
        """Logits (B, T) for inputs (B, T, C)."""
        raise NotImplementedError

    def init_state(self, n: int) -> State:
        """Zero state for ``n`` new tracks."""
        raise NotImplementedError

    def step(self, x: Tensor, state: State) -> tuple[Tensor, State]:
        """Advance ``n`` tracks by one frame: ``x`` (n, C) → logits (n,), new state."""
        raise NotImplementedError

    def stepper(self, n: int) -> Stepper | None:
        """An in-place, preallocated :class:`Stepper` for ``n`` tracks, or ``None`` (use :meth:`step`)."""
        return None


class Stepper:
    """Fast one-frame advance of a fixed set of ``n`` tracks, in place on preallocated buffers.

    Feature-major: tracks are the *columns* of every buffer, so each gate / tap / channel block is a
    contiguous row slice and one frame is a few BLAS ``addmm`` calls plus in-place pointwise ops, with
    no allocation. The weights are a snapshot taken when the stepper is built (in eval mode): build a
    new one after changing the net. :meth:`load` / :meth:`export` convert from / to the net's canonical
    :data:`State` (track = dim 0, as :meth:`CausalNet.step` uses), so both paths can hand over.
    """

    n: int

    def input(self) -> np.ndarray:
        """float32 (C, n) view to write the next frame's normalised inputs into (before :meth:`step`)."""
        raise NotImplementedError

    def step(self) -> Tensor:
        """Advance all ``n`` tracks by the frame in :meth:`input`; logits (1, n), a buffer overwritten by
        the next call."""
        raise NotImplementedError

    def reset(self, cols: Tensor) -> None:
        """Zero state (fresh tracks) for the track columns ``cols`` (long)."""
        raise NotImplementedError

    def load(self, state: State) -> None:
        """Take the canonical per-track state (each tensor (n, ...))."""
        raise NotImplementedError

    def export(self) -> State:
        """The canonical per-track state (fresh tensors)."""
        raise NotImplementedError


class RNNNet(CausalNet):
    """Unidirectional LSTM or GRU (``layers`` stacked, ``hidden`` units) and a linear head per step."""

    def __init__(self, kind: str, in_ch: int, hidden: int, layers: int, dropout: float) -> None:
        super().__init__()
        self.kind = kind
        self.layers = layers
        self.hidden = hidden
        cls = nn.LSTM if kind == ModelKind.LSTM else nn.GRU
        self.rnn = cls(in_ch, hidden, layers, batch_first=True, dropout=dropout if layers > 1 else 0.0)
        self.head = nn.Linear(hidden, 1)

    def forward(self, x: Tensor) -> Tensor:
        out, _ = self.rnn(x)
        return self.head(out).squeeze(-1)

    def init_state(self, n: int) -> State:
        per_layer = 2 if self.kind == ModelKind.LSTM else 1
        return [torch.zeros(n, self.hidden) for _ in range(per_layer * self.layers)]

    def step(self, x: Tensor, state: State) -> tuple[Tensor, State]:
        """One frame with the fused cell kernels on the same weights as the sequence ``forward``;
        state = ``[h_0, c_0, h_1, c_1, ...]`` (LSTM) or ``[h_0, h_1, ...]`` (GRU), each (n, hidden)."""
        new: State = []
        inp = x
        for k in range(self.layers):
            w = [getattr(self.rnn, f"{n}_l{k}") for n in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
            if self.kind == ModelKind.LSTM:
                h, c = torch.lstm_cell(inp, (state[2 * k], state[2 * k + 1]), *w)
                new += [h, c]
            else:
                h = torch.gru_cell(inp, state[k], *w)
                new.append(h)
            inp = h
        return self.head(inp).squeeze(-1), new

    def stepper(self, n: int) -> Stepper:
        return RNNStepper(self, n)


def _col(t: Tensor) -> Tensor:
    return t.detach().reshape(-1, 1).clone()


class RNNStepper(Stepper):
    """LSTM / GRU, one fused ``mm`` per layer on ``[input; 1; h]`` (rows) with the net's weights.

    Layer k keeps ``xh_k`` (in_k + 1 + H, n): rows ``[:in_k]`` its input, row ``in_k`` ones (the bias
    is that column of the weight, so one ``mm`` does it all), rows ``[in_k + 1:]`` its hidden state h_k;
    ``gates_k`` (4H, n). LSTM gate rows are reordered to (i, f, o, g) so one ``sigmoid_`` covers
    three gates; the cell is ``c = f c + i g``, ``h = o tanh(c)``. GRU rows are (r, z, n_x, n_h) with
    the weight ``[[W_ir, W_hr], [W_iz, W_hz], [W_in, 0], [0, W_hn]]`` so that
    ``n = tanh(n_x + r n_h)`` and ``h = n + z (h - n)`` as in :class:`torch.nn.GRU`.
    """

    def __init__(self, net: RNNNet, n: int) -> None:
        self.n = n
        self.kind = net.kind
        hid = net.hidden
        rnn = net.rnn
        self.w: list[Tensor] = []
        self.xh: list[Tensor] = []
        self.gates: list[Tensor] = []
        self.c: list[Tensor] = []
        with torch.no_grad():
            for k in range(net.layers):
                w_ih = getattr(rnn, f"weight_ih_l{k}").detach()
                w_hh = getattr(rnn, f"weight_hh_l{k}").detach()
                b_ih = getattr(rnn, f"bias_ih_l{k}").detach()
                b_hh = getattr(rnn, f"bias_hh_l{k}").detach()
                n_in = w_ih.shape[1]
                if self.kind == ModelKind.LSTM:
                    order = torch.cat(
                        [
                            torch.arange(0, 2 * hid),
                            torch.arange(3 * hid, 4 * hid),
                            torch.arange(2 * hid, 3 * hid),
                        ]
                    )
                    w = torch.cat([w_ih, w_hh], dim=1)[order]
                    b = (b_ih + b_hh)[order]
                else:
                    w = torch.zeros(4 * hid, n_in + hid)
                    w[: 2 * hid, :n_in] = w_ih[: 2 * hid]
                    w[: 2 * hid, n_in:] = w_hh[: 2 * hid]
                    w[2 * hid : 3 * hid, :n_in] = w_ih[2 * hid :]
                    w[3 * hid :, n_in:] = w_hh[2 * hid :]
                    b = torch.cat([b_ih[: 2 * hid] + b_hh[: 2 * hid], b_ih[2 * hid :], b_hh[2 * hid :]])
                self.w.append(torch.cat([w[:, :n_in], b[:, None], w[:, n_in:]], dim=1).contiguous())
                xh = torch.zeros(n_in + 1 + hid, n)
                xh[n_in] = 1.0
                self.xh.append(xh)
                self.gates.append(torch.empty(4 * hid, n))
                self.c.append(torch.zeros(hid, n))
            self.head_w = net.head.weight.detach().clone()
            self.head_b = _col(net.head.bias)
        self.hid = hid
        self.h = [xh[xh.shape[0] - hid :] for xh in self.xh]
        self.logits = torch.empty(1, n)
        self._x = self.xh[0][: self.xh[0].shape[0] - hid - 1].numpy()
        g = self.gates
        h = hid
        if self.kind == ModelKind.LSTM:
            self._v = [(gk[: 3 * h], gk[3 * h :], gk[:h], gk[h : 2 * h], gk[2 * h : 3 * h]) for gk in g]
        else:
            self._v = [(gk[: 2 * h], gk[:h], gk[h : 2 * h], gk[2 * h : 3 * h], gk[3 * h :]) for gk in g]

    def input(self) -> np.ndarray:
        return self._x

    def step(self) -> Tensor:
        last = len(self.w) - 1
        for k, (w, xh, gates, h) in enumerate(zip(self.w, self.xh, self.gates, self.h, strict=True)):
            torch.mm(w, xh, out=gates)
            if self.kind == ModelKind.LSTM:
                sig, g, i, f, o = self._v[k]
                c = self.c[k]
                sig.sigmoid_()
                g.tanh_()
                c.mul_(f).addcmul_(i, g)
                torch.tanh(c, out=h)
                h.mul_(o)
            else:
                rz, r, z, nx, nh = self._v[k]
                rz.sigmoid_()
                nh.mul_(r)
                nx.add_(nh).tanh_()
                h.sub_(nx).mul_(z).add_(nx)
            if k < last:
                self.xh[k + 1][: self.hid].copy_(h)
        return torch.addmm(self.head_b, self.head_w, self.h[last], out=self.logits)

    def reset(self, cols: Tensor) -> None:
        for h, c in zip(self.h, self.c, strict=True):
            h.index_fill_(1, cols, 0.0)
            c.index_fill_(1, cols, 0.0)

    def load(self, state: State) -> None:
        per = 2 if self.kind == ModelKind.LSTM else 1
        for k, h in enumerate(self.h):
            h.copy_(state[per * k].T)
            if per == 2:
                self.c[k].copy_(state[2 * k + 1].T)

    def export(self) -> State:
        out: State = []
        for k, h in enumerate(self.h):
            out.append(h.T.contiguous())
            if self.kind == ModelKind.LSTM:
                out.append(self.c[k].T.contiguous())
        return out


class CausalConv1d(nn.Module):
    """Conv1d with ``(kernel - 1) * dilation`` zeros padded on the left only: (B, C, T) → (B, C', T)."""

    def __init__(self, in_ch: int, out_ch: int, kernel: int, dilation: int) -> None:
        super().__init__()
        self.pad = (kernel - 1) * dilation
        self.conv = nn.Conv1d(in_ch, out_ch, kernel, dilation=dilation)

    def forward(self, x: Tensor) -> Tensor:
        return self.conv(fn.pad(x, (self.pad, 0)))

    def init_state(self, n: int) -> Tensor:
        """Ring of the last ``pad + 1`` inputs, (n, C, pad + 1), zeros = the left padding."""
        return torch.zeros(n, self.conv.in_channels, self.pad + 1)

    def step(self, x: Tensor, buf: Tensor) -> tuple[Tensor, Tensor]:
        """``x`` (n, C) → output (n, C'), updated buffer."""
        buf = torch.cat([buf[:, :, 1:], x[:, :, None]], dim=2)
        return self.conv(buf)[:, :, 0], buf


class TCNBlock(nn.Module):
    """Two dilated causal convs with ReLU, dropout and a residual connection (1x1 conv if needed)."""

    def __init__(self, in_ch: int, out_ch: int, kernel: int, dilation: int, dropout: float) -> None:
        super().__init__()
        self.conv1 = CausalConv1d(in_ch, out_ch, kernel, dilation)
        self.conv2 = CausalConv1d(out_ch, out_ch, kernel, dilation)
        self.drop = nn.Dropout(dropout)
        self.skip = nn.Conv1d(in_ch, out_ch, 1) if in_ch != out_ch else None

    def forward(self, x: Tensor) -> Tensor:
        h = self.drop(torch.relu(self.conv1(x)))
        h = self.drop(torch.relu(self.conv2(h)))
        res = x if self.skip is None else self.skip(x)
        return torch.relu(h + res)

    def step(self, x: Tensor, bufs: State) -> tuple[Tensor, State]:
        """One frame, ``x`` (n, C); ``bufs`` = the two convs' buffers."""
        h, b1 = self.conv1.step(x, bufs[0])
        h, b2 = self.conv2.step(torch.relu(h), bufs[1])
        res = x if self.skip is None else self.skip(x[:, :, None])[:, :, 0]
        return torch.relu(torch.relu(h) + res), [b1, b2]


class TCNNet(CausalNet):
    """Temporal convolutional network: ``levels`` blocks with dilations 1, 2, 4, ... and a linear head.

    Receptive field ``1 + 2 (kernel - 1) (2**levels - 1)`` frames; streaming keeps per-conv rings of it.
    """

    def __init__(self, in_ch: int, channels: int, levels: int, kernel: int, dropout: float) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(
            TCNBlock(in_ch if i == 0 else channels, channels, kernel, 2**i, dropout) for i in range(levels)
        )
        self.head = nn.Linear(channels, 1)
        self.receptive_field = 1 + 2 * (kernel - 1) * (2**levels - 1)

    def forward(self, x: Tensor) -> Tensor:
        h = x.transpose(1, 2)
        for block in self.blocks:
            h = block(h)
        return self.head(h.transpose(1, 2)).squeeze(-1)

    def init_state(self, n: int) -> State:
        state: State = []
        for block in self._blocks():
            state += [block.conv1.init_state(n), block.conv2.init_state(n)]
        return state

    def _blocks(self) -> list[TCNBlock]:
        return [cast(TCNBlock, b) for b in self.blocks]

    def step(self, x: Tensor, state: State) -> tuple[Tensor, State]:
        new: State = []
        h = x
        for i, block in enumerate(self._blocks()):
            h, bufs = block.step(h, state[2 * i : 2 * i + 2])
            new += bufs
        return self.head(h).squeeze(-1), new

    def stepper(self, n: int) -> Stepper:
        return TCNStepper(self, n)


class _Ring:
    """Inputs of one conv at the frames of one phase (frame index mod dilation), dilation 1 inside:
    a sliding window of ``kernel`` slots (C input rows + a row of ones each, n columns) over ``length``
    slots, so the taps of the current frame are one contiguous (kernel (C + 1), n) block and the bias
    rides in the weight; when the window reaches the end, its ``kernel - 1`` past slots are copied to
    the front (every ``length - kernel + 1`` frames)."""

    def __init__(self, ch: int, kernel: int, n: int) -> None:
        self.ch, self.kernel = ch, kernel
        self.length = 2 * (kernel - 1) + 8
        rows = self.rows = ch + 1
        self.store = torch.zeros(self.length * rows, n)
        self.data = self.store.view(self.length, rows, n)[:, :ch]
        self.clear()
        last = self.length - kernel
        self.win = [self.store[p * rows : (p + kernel) * rows] for p in range(last + 1)]
        self.cur = [
            self.store[(p + kernel - 1) * rows : (p + kernel - 1) * rows + ch] for p in range(last + 1)
        ]
        self.cur_np = [c.numpy() for c in self.cur]
        self.p = 0

    def clear(self) -> None:
        self.store.zero_()
        self.store.view(self.length, self.rows, -1)[:, self.ch] = 1.0

    def advance(self) -> None:
        if self.p + self.kernel < self.length:
            self.p += 1
            return
        k, r = self.kernel, self.rows
        self.store[: (k - 1) * r].copy_(self.store[(self.p + 1) * r : (self.p + k) * r])
        self.p = 0

    def slot(self, back: int) -> Tensor:
        """(C, n) input ``back`` uses before the current slot (1 = previous frame of this phase)."""
        at = self.p + self.kernel - 1 - back
        return self.store[at * self.rows : at * self.rows + self.ch]


class _ConvSteps:
    """One causal conv in the stepper: weight (C', kernel (C + 1)), tap-major columns, each tap's
    ``W[:, :, m]`` then a bias column (the bias on the current tap, zeros on the others), ``dilation``
    rings."""

    def __init__(self, conv: CausalConv1d, n: int) -> None:
        w = conv.conv.weight.detach()  # (C', C, k)
        self.out_ch, self.in_ch, self.kernel = w.shape
        self.dilation = int(conv.conv.dilation[0])
        self.pad = conv.pad
        taps = w.permute(0, 2, 1)  # (C', k, C)
        bias = torch.zeros(self.out_ch, self.kernel, 1)
        bias[:, -1, 0] = cast(Tensor, conv.conv.bias).detach()
        self.w = torch.cat([taps, bias], dim=2).reshape(self.out_ch, -1).contiguous()
        self.rings = [_Ring(self.in_ch, self.kernel, n) for _ in range(self.dilation)]

    def load(self, buf: Tensor) -> None:
        """Canonical ring ``buf`` (n, C, pad + 1): index i holds frame i - pad - 1 relative to the next."""
        k, d, pad = self.kernel, self.dilation, self.pad
        for phase, ring in enumerate(self.rings):
            ring.p = 0
            ring.clear()
            for m in range(1, k):
                ring.slot(m).copy_(buf[:, :, phase - m * d + pad + 1].T)

    def export(self, s: int) -> Tensor:
        k, d, pad = self.kernel, self.dilation, self.pad
        n = self.rings[0].store.shape[1]
        buf = torch.zeros(n, self.in_ch, pad + 1)
        for j in range(1, pad + 1):
            t = s - j
            phase = t % d
            nxt = s + (phase - s) % d
            m = (nxt - t) // d
            assert 1 <= m <= k - 1
            buf[:, :, pad + 1 - j] = self.rings[phase].slot(m).T
        return buf


class TCNStepper(Stepper):
    """TCN, one ``mm`` per causal conv: conv ``j`` keeps ``dilation`` phase rings of its past inputs
    (only the last ``(kernel - 1) * dilation`` frames are ever read), and each layer's output is written
    straight into the next conv's current slot. Block ``i >= 1`` skips the outer ReLU of the residual
    sum: its input is a ReLU output, so ``relu(h) + x >= 0`` already."""

    def __init__(self, net: TCNNet, n: int) -> None:
        self.n = n
        self.s = 0
        self.convs: list[tuple[_ConvSteps, _ConvSteps]] = []
        self.skips: list[tuple[Tensor, Tensor] | None] = []
        self.tmp: list[Tensor] = []
        with torch.no_grad():
            for block in net._blocks():
                c1, c2 = _ConvSteps(block.conv1, n), _ConvSteps(block.conv2, n)
                self.convs.append((c1, c2))
                sk = block.skip
                self.skips.append(
                    None
                    if sk is None
                    else (sk.weight.detach()[:, :, 0].contiguous(), _col(cast(Tensor, sk.bias)))
                )
                self.tmp.append(torch.empty(c2.out_ch, n))
            self.head_w = net.head.weight.detach().clone()
            self.head_b = _col(net.head.bias)
        self.out = torch.empty(self.convs[-1][1].out_ch, n)
        self.logits = torch.empty(1, n)

    def input(self) -> np.ndarray:
        c1 = self.convs[0][0]
        ring = c1.rings[self.s % c1.dilation]
        return ring.cur_np[ring.p]

    def step(self) -> Tensor:
        s = self.s
        last = len(self.convs) - 1
        for i, (c1, c2) in enumerate(self.convs):
            r1 = c1.rings[s % c1.dilation]
            r2 = c2.rings[s % c2.dilation]
            x = r1.cur[r1.p]
            y1 = r2.cur[r2.p]
            torch.mm(c1.w, r1.win[r1.p], out=y1)
            y1.relu_()
            h = torch.mm(c2.w, r2.win[r2.p], out=self.tmp[i])
            h.relu_()
            if i < last:
                nc = self.convs[i + 1][0]
                nr = nc.rings[s % nc.dilation]
                dest = nr.cur[nr.p]
            else:
                dest = self.out
            skip = self.skips[i]
            if skip is not None:
                torch.addmm(skip[1], skip[0], x, out=dest)
                dest.add_(h).relu_()
            else:
                torch.add(h, x, out=dest)
                if i == 0:
                    dest.relu_()
            r1.advance()
            r2.advance()
        self.s = s + 1
        return torch.addmm(self.head_b, self.head_w, self.out, out=self.logits)

    def reset(self, cols: Tensor) -> None:
        for c1, c2 in self.convs:
            for ring in (*c1.rings, *c2.rings):
                ring.data.index_fill_(2, cols, 0.0)

    def load(self, state: State) -> None:
        self.s = 0
        for i, (c1, c2) in enumerate(self.convs):
            c1.load(state[2 * i])
            c2.load(state[2 * i + 1])

    def export(self) -> State:
        out: State = []
        for c1, c2 in self.convs:
            out += [c1.export(self.s), c2.export(self.s)]
        return out


TTC_CAP_S = 10.0


def _axis_interval(a: Tensor, b: Tensor, c: Tensor) -> tuple[Tensor, Tensor]:
    """Times ``t`` with ``|a + b t| < c`` (one separating axis of two boxes in uniform relative motion):
    the open interval (lo, hi); the whole line when ``b`` is 0 and ``|a| < c``, empty (lo > hi) when
    ``b`` is 0 otherwise."""
    inf = torch.full_like(a, math.inf)
    still = b.abs() < 1e-9
    b_safe = torch.where(still, torch.ones_like(b), b)
    t1, t2 = (-c - a) / b_safe, (c - a) / b_safe
    lo, hi = torch.minimum(t1, t2), torch.maximum(t1, t2)
    inside = a.abs() < c
    lo = torch.where(still, torch.where(inside, -inf, inf), lo)
    hi = torch.where(still, torch.where(inside, inf, -inf), hi)
    return lo, hi


def box_time_to_collision(
    px: Tensor, py: Tensor, ux: Tensor, uy: Tensor, heading: Tensor, length_m: float, width_m: float
) -> Tensor:
    """Exact time until two equal ``length_m`` x ``width_m`` boxes touch under constant velocities.

    The ego box sits at the origin along +x; the target box's centre is at ``(px, py)`` and moves at
    ``(ux, uy)`` relative to the ego, its long axis at ``heading`` (radians CCW from +x), all in the
    ego frame. On each of the four separating axes (the boxes' edge normals) the projections overlap
    on an interval of time; the boxes overlap on the intersection of the four. Returns the start of
    that intersection (0 if they overlap now), ``inf`` if it is empty or over.
    """
    hl, hw = 0.5 * length_m, 0.5 * width_m
    cb, sb = torch.cos(heading), torch.sin(heading)
    r1 = hl * cb.abs() + hw * sb.abs()
    r2 = hl * sb.abs() + hw * cb.abs()
    axes = (
        (px, ux, hl + r1),
        (py, uy, hw + r2),
        (px * cb + py * sb, ux * cb + uy * sb, r1 + hl),
        (py * cb - px * sb, uy * cb - ux * sb, r2 + hw),
    )
    enter = torch.full_like(px, -math.inf)
    leave = torch.full_like(px, math.inf)
    for a, b, c in axes:
        lo, hi = _axis_interval(a, b, c)
        enter, leave = torch.maximum(enter, lo), torch.minimum(leave, hi)
    hit = (enter < leave) & (leave > 0)
    return torch.where(hit, enter.clamp_min(0.0), torch.full_like(px, math.inf))


class TTCNet(CausalNet):
    """Physics baseline: risk from the time to collision (TTC) of the two vehicle boxes, as SUMO's SSM
    device defines it (the time until the boxes touch if both keep their speed), from what the ego
    perceives.

    From the (de-normalised) features: target centre ``p = d (cos θ, -sin θ)`` and relative velocity
    ``u = v (cos ψ, -sin ψ)`` in the ego frame (θ, ψ positive to the right), the ego's own speed ``v_e``
    (``data.ego_speed``, the last channel), so the target moves over the ground at ``u + (v_e, 0)`` and
    its box points that way. Both keep their velocity (straight-line extrapolation: perception knows
    no paths; SSM extrapolates along the routes); :func:`box_time_to_collision` gives the exact TTC,
    capped at ``TTC_CAP_S`` (no conflict). With ``data.v2v_ttc`` (``intent``), a frame whose V2V message
    gave the TTC along both routes uses that one instead (SSM's own extrapolation; none predicted:
    ``TTC_CAP_S``). ``logit = coef * TTC + intercept``, a logistic fit on the
    training data (:func:`models.training.fit_ttc`), so it warns (p > 0.5) below the fitted threshold
    ``-intercept / coef`` seconds (FCW practice: ~2.1 s). Memoryless per frame.
    """

    trainable = False
    mean: Tensor
    std: Tensor
    coef: Tensor
    intercept: Tensor

    def __init__(
        self, in_ch: int, sincos: bool, length_m: float, width_m: float, intent: bool = False
    ) -> None:
        super().__init__()
        self.sincos = sincos
        self.intent = intent
        self.length_m, self.width_m = float(length_m), float(width_m)
        self.register_buffer("mean", torch.zeros(in_ch))
        self.register_buffer("std", torch.ones(in_ch))
        self.register_buffer("coef", torch.tensor(-1.0))
        self.register_buffer("intercept", torch.tensor(2.1))

    def time_to_conflict(self, x: Tensor) -> Tensor:
        """TTC in seconds, shape x.shape[:-1], from normalised inputs ``x`` (..., C), in [0, TTC_CAP_S]."""
        raw = x * self.std + self.mean
        if self.sincos:
            d, st, ct, sp, cp, v = (raw[..., i] for i in range(6))
        else:
            d, th, ps, v = (raw[..., i] for i in range(4))
            st, ct, sp, cp = torch.sin(th), torch.cos(th), torch.sin(ps), torch.cos(ps)
        ego_v = raw[..., -1]
        px, py = d * ct, -d * st
        ux, uy = v * cp, -v * sp
        heading = torch.atan2(uy, ux + ego_v)
        ttc = box_time_to_collision(px, py, ux, uy, heading, self.length_m, self.width_m)
        if self.intent:  # the V2V intent TTC along both routes where a message gave it
            inv_hz, known = raw[..., -3], raw[..., -2] > 0.5
            along = torch.where(inv_hz > 0, 1.0 / inv_hz.clamp_min(1e-9), torch.full_like(inv_hz, TTC_CAP_S))
            ttc = torch.where(known, along, ttc)
        return ttc.clamp(0.0, TTC_CAP_S)

    def forward(self, x: Tensor) -> Tensor:
        return self.coef * self.time_to_conflict(x) + self.intercept

    def init_state(self, n: int) -> State:
        return []

    def step(self, x: Tensor, state: State) -> tuple[Tensor, State]:
        return self.forward(x), state


Builder = Callable[[ModelConfig, DataConfig], CausalNet]


def _n_in(data: DataConfig) -> int:
    from sightline.models.dataset import n_channels

    return n_channels(data)


REGISTRY: dict[str, Builder] = {
    ModelKind.LSTM: lambda m, d: RNNNet(ModelKind.LSTM, _n_in(d), m.hidden, m.layers, m.dropout),
    ModelKind.GRU: lambda m, d: RNNNet(ModelKind.GRU, _n_in(d), m.hidden, m.layers, m.dropout),
    ModelKind.TCN: lambda m, d: TCNNet(_n_in(d), m.channels, m.levels, m.kernel_size, m.dropout),
    ModelKind.TTC: lambda m, d: TTCNet(
        _n_in(d), d.angles == "sincos", m.ttc_length_m, m.ttc_width_m, d.v2v_ttc
    ),
}


def build_net(model: ModelConfig, data: DataConfig) -> CausalNet:
    """Instantiate ``model.name`` from :data:`REGISTRY`; unknown names list the valid ones."""
    try:
        check_model_name(model.name)
    except ValueError as exc:
        raise TrainConfigError(str(exc)) from None
    return REGISTRY[model.name](model, data)
