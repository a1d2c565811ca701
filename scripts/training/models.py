"""HistRep (AttModel + GCN) and DeFT-Net (the same with dual-window channels), per method.md B/C.

Written from the description in shared/design/method.md; the joint count is a parameter
(``in_features`` = 3 x joints, doubled for DeFT's dual window). Inputs are (B, N, D) in mm.
"""
import math
import os
import sys

import numpy as np
import torch
from torch import nn

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import _repo  # noqa: E402,F401  (deftnet_addon importable)
from deftnet_addon.core.body import LEG_JOINTS  # noqa: E402
from deftnet_addon.core.dct import dct_matrix  # noqa: E402
from deftnet_addon.core.skeleton import CANONICAL_JOINTS, CANONICAL_PARENTS  # noqa: E402


class GraphConv(nn.Module):
    """A (H W) + b with a fully learnable node adjacency A (method.md B.7)."""

    def __init__(self, fin, fout, nodes):
        super().__init__()
        stdv = 1.0 / math.sqrt(fout)
        self.weight = nn.Parameter(torch.empty(fin, fout).uniform_(-stdv, stdv))
        self.att = nn.Parameter(torch.empty(nodes, nodes).uniform_(-stdv, stdv))
        self.bias = nn.Parameter(torch.empty(fout).uniform_(-stdv, stdv))

    def forward(self, x):
        return torch.matmul(self.att, torch.matmul(x, self.weight)) + self.bias


class ShardDropout(nn.Dropout):
    """nn.Dropout that, given ``shard = (first, total)`` (one rank's rows of a global batch
    of ``total`` windows), draws the mask of the whole global batch and keeps its own rows:
    the masks one process would draw for that batch with the same RNG state (data-parallel
    training, see :func:`shard_layers`). ``shard`` None: plain nn.Dropout."""

    shard = None

    def forward(self, x):
        if self.shard is None or not self.training or self.p == 0.0:
            return super().forward(x)
        first, total = self.shard
        noise = torch.empty((total,) + tuple(x.shape[1:]), dtype=x.dtype, device=x.device)
        noise = noise.bernoulli_(1.0 - self.p)[first:first + x.shape[0]]
        return x * noise.div_(1.0 - self.p)


class _BN(nn.Module):
    """BatchNorm1d over node x channel after flattening; with ``sync`` set (data-parallel
    training) the batch statistics are those of the global batch (:func:`_global_batch_norm`)."""

    sync = False

    def __init__(self, nodes, features):
        super().__init__()
        self.bn = nn.BatchNorm1d(nodes * features)

    def forward(self, x):
        b, n, f = x.shape
        flat = x.reshape(b, n * f)
        y = _global_batch_norm(self.bn, flat) if self.sync and self.training else self.bn(flat)
        return y.reshape(b, n, f)


class _SumOverRanks(torch.autograd.Function):
    """The sum of a tensor over all ranks, whose gradient is the sum of the ranks' gradients."""

    @staticmethod
    def forward(ctx, t):
        import torch.distributed as dist
        t = t.clone()
        dist.all_reduce(t)
        return t

    @staticmethod
    def backward(ctx, grad):
        import torch.distributed as dist
        grad = grad.clone()
        dist.all_reduce(grad)
        return grad


def _global_batch_norm(bn, x):
    """Training-mode ``bn(x)`` with the mean and variance of the rows of every rank (an
    autograd all-reduce of float64 sums, so the backward pass is the global batch's too);
    running statistics updated as nn.BatchNorm1d does (unbiased variance)."""
    c = x.shape[1]
    x64 = x.double()
    local = torch.cat((x64.sum(0), (x64 * x64).sum(0),
                       torch.full((1,), float(x.shape[0]), dtype=torch.float64, device=x.device)))
    stats = _SumOverRanks.apply(local)
    count = stats[-1]
    mean = stats[:c] / count
    var = (stats[c:2 * c] / count - mean * mean).clamp_min(0.0)
    with torch.no_grad():
        bn.num_batches_tracked += 1
        m = bn.momentum if bn.momentum is not None else 1.0 / float(bn.num_batches_tracked)
        bn.running_mean.mul_(1.0 - m).add_(m * mean.to(x.dtype))
        bn.running_var.mul_(1.0 - m).add_(m * (var * count / (count - 1)).to(x.dtype))
    scale = bn.weight / torch.sqrt(var.to(x.dtype) + bn.eps)
    return (x - mean.to(x.dtype)) * scale + bn.bias


def shard_layers(model, first=None, total=None):
    """Prepare ``model`` for one rank's part of a global batch: rows ``first`` ..
    of ``total`` (None: one process, the layers as nn.Dropout / nn.BatchNorm1d). Dropout then
    draws the global batch's masks and batch norm uses its statistics, so that data-parallel
    training matches one process on the same global batch and seed."""
    for layer in model.modules():
        if isinstance(layer, ShardDropout):
            layer.shard = None if total is None else (first, total)
        elif isinstance(layer, _BN):
            layer.sync = total is not None


class GCBlock(nn.Module):
    def __init__(self, features, nodes, p_dropout):
        super().__init__()
        self.gc1, self.bn1 = GraphConv(features, features, nodes), _BN(nodes, features)
        self.gc2, self.bn2 = GraphConv(features, features, nodes), _BN(nodes, features)
        self.drop = ShardDropout(p_dropout)

    def forward(self, x):
        y = self.drop(torch.tanh(self.bn1(self.gc1(x))))
        y = self.drop(torch.tanh(self.bn2(self.gc2(y))))
        return y + x


class GCN(nn.Module):
    def __init__(self, fin, hidden, stages, nodes, p_dropout=0.3):
        super().__init__()
        self.gc1, self.bn1 = GraphConv(fin, hidden, nodes), _BN(nodes, hidden)
        self.blocks = nn.ModuleList(GCBlock(hidden, nodes, p_dropout) for _ in range(stages))
        self.gc7 = GraphConv(hidden, fin, nodes)
        self.drop = ShardDropout(p_dropout)

    def forward(self, x):
        y = self.drop(torch.tanh(self.bn1(self.gc1(x))))
        for block in self.blocks:
            y = block(y)
        return self.gc7(y) + x


class AttModel(nn.Module):
    """Attention over DCT sub-sequences + GCN. Returns (B, M+T, D): M reconstructed, T future.

    ``future_pad``: what the T future frames of the residual base hold: ``"last"`` (the
    paper: the last observed pose repeated), ``"velocity"`` (constant-velocity
    extrapolation of the last two poses), so the network learns a correction of the trivial
    forecast and its first frames continue the observed motion, ``"hips_velocity"``
    (the whole pose carried along at the hips' velocity, each joint's own velocity relative
    to the hips damped by half per frame from the first: the trajectory continues, the limbs
    do not fly off), or ``"decaying_velocity"`` (the same, but each joint's own velocity
    kept whole for the first frame and halved at every frame after it: frame 1 is the
    constant-velocity forecast, the limbs then come to rest within about two frames' travel),
    or ``"mean_hips_velocity"`` (the decaying velocity, except that the velocity the whole
    pose is carried at settles, by the same halving, from the last frame's hips velocity to
    the hips' mean velocity over the last :data:`HIPS_MEAN_FRAMES` observed frames: frame 1
    is still constant velocity, but the swing of the hips' speed within a step is not
    carried forward), or ``"previous_cycle"`` (dual window only, with W2 one gait cycle
    minus T frames behind W1, so that W2's last T + 1 frames are the previous cycle's poses
    from one cycle before W1's last frame: the mean-hips-velocity base with each joint's
    motion relative to the hips replaced, from frame 2 on, by the previous cycle's, turned
    by the heading change over the cycle: frame k is mixed (1 - 0.5^(k-1)) of the replay, so
    frame 1 is still constant velocity), or ``"previous_cycle_hips"`` (the same with the hips
    trajectory mixed in the same way with the previous cycle's, turned likewise), or
    ``"gated_cycle"`` (``previous_cycle_hips`` with the replay's share scaled by a gate of
    the motion's periodicity: the mean root-relative distance of W1's last 10 poses from the
    poses one cycle before them, over the last pose's leg length, gives 1 up to
    :data:`GATE_LEG` [0] and 0 from [1] on, linearly between; aperiodic motion keeps the
    mean-hips-velocity base).
    Canonical-joint layout: the hips are the first joint of each window.

    ``second_window_nodes``: for a dual-window model, how many graph nodes the second window
    (the last half of the channels) gets: None gives each of its channels a node of its own
    (the paper); a smaller number projects its DCT features onto that many nodes by a learned
    linear map (a smaller second-window branch). Only the first window's channels are read
    out, so the output has ``D/2 + second_window_nodes`` channels then.
    """

    FUTURE_PADS = ("last", "velocity", "hips_velocity", "decaying_velocity",
                   "mean_hips_velocity", "previous_cycle", "previous_cycle_hips", "gated_cycle")
    REPLAY_PADS = ("previous_cycle", "previous_cycle_hips", "gated_cycle")
    GATE_LEG = (0.04, 0.08)                         # the pose blend's periodicity bands
    LEG_BONES = tuple((CANONICAL_PARENTS[j], j) for j in LEG_JOINTS)     # (parent, joint)
    HEADING_JOINTS = tuple(CANONICAL_JOINTS.index(n) for n in
                           ("hip_l", "hip_r", "shoulder_l", "shoulder_r"))   # features.py's
    LIMB_DAMPING = 0.5
    HIPS_MEAN_FRAMES = 25

    def __init__(self, in_features, d_model=256, num_stage=12, kernel_size=10, dct_n=20,
                 input_n=50, output_n=10, p_dropout=0.3, future_pad="last",
                 second_window_nodes=None):
        super().__init__()
        if future_pad not in self.FUTURE_PADS:
            raise ValueError(f"future_pad must be one of {self.FUTURE_PADS}, got {future_pad!r}")
        if future_pad in self.REPLAY_PADS and in_features != 6 * len(CANONICAL_JOINTS):
            raise ValueError(f"future_pad {future_pad!r} needs a dual-window model of the "
                             f"{len(CANONICAL_JOINTS)} canonical joints")
        self.future_pad = future_pad
        assert kernel_size == 10, "the conv encoders see exactly 10 frames (6 + 5 - 1)"
        self.D, self.N, self.T, self.M, self.K = in_features, input_n, output_n, kernel_size, dct_n
        self.L = kernel_size + output_n

        def encoder():
            return nn.Sequential(nn.Conv1d(in_features, d_model, 6, bias=False), nn.ReLU(),
                                 nn.Conv1d(d_model, d_model, 5, bias=False), nn.ReLU())
        self.convQ, self.convK = encoder(), encoder()
        nodes = in_features
        self.w2_proj = None
        if second_window_nodes is not None:
            half = in_features // 2
            if in_features % 2 or not 0 < second_window_nodes <= half:
                raise ValueError(f"second_window_nodes must be in 1..{half} for a dual window "
                                 f"of {in_features} channels, got {second_window_nodes}")
            bound = math.sqrt(3.0 / half)                  # rows of unit norm on average
            self.w2_proj = nn.Parameter(
                torch.empty(second_window_nodes, half).uniform_(-bound, bound))
            nodes = half + second_window_nodes
        self.gcn = GCN(2 * dct_n, d_model, num_stage, nodes, p_dropout)
        c = torch.tensor(dct_matrix(self.L), dtype=torch.float32)
        self.register_buffer("dct", c[:dct_n].clone())                 # (K, L)
        self.register_buffer("idct", c.t()[:, :dct_n].clone())         # (L, K)
        vn = input_n - kernel_size - output_n + 1
        sub = np.arange(self.L)[None, :] + np.arange(vn)[:, None]     # (vn, L)
        self.register_buffer("sub_idx", torch.tensor(sub.reshape(-1), dtype=torch.long))
        pad = list(range(input_n - kernel_size, input_n)) + [input_n - 1] * output_n
        self.register_buffer("pad_idx", torch.tensor(pad, dtype=torch.long))
        steps = [0.0] * kernel_size + [float(i) for i in range(1, output_n + 1)]
        self.register_buffer("pad_steps", torch.tensor(steps).reshape(-1, 1),
                             persistent=False)                      # (L, 1)
        d = self.LIMB_DAMPING
        first = 0 if future_pad in ("decaying_velocity", "mean_hips_velocity",
                                    *self.REPLAY_PADS) else 1
        damped = [0.0] * kernel_size + [sum(d ** j for j in range(first, first + i))
                                        for i in range(1, output_n + 1)]
        self.register_buffer("pad_damped", torch.tensor(damped).reshape(-1, 1),
                             persistent=False)                      # (L, 1)
        window = 57 if in_features % 57 == 0 else in_features      # the hips of each window
        hips = [c - c % window + c % 3 for c in range(in_features)]
        self.register_buffer("pad_hips", torch.tensor(hips, dtype=torch.long), persistent=False)
        replay = [0.0] * kernel_size + [1.0 - 0.5 ** (i - 1) for i in range(1, output_n + 1)]
        self.register_buffer("pad_replay", torch.tensor(replay).reshape(-1, 1),
                             persistent=False)                      # (L, 1)
        self.vn = vn

    def forward(self, src):
        n, t, m, k, d = self.N, self.T, self.M, self.K, self.D
        src = src[:, :n]
        b = src.shape[0]
        sub = torch.index_select(src, 1, self.sub_idx).reshape(b, self.vn, self.L, d)
        value = torch.matmul(self.dct, sub)                             # (B, vn, K, D)
        value = value.transpose(2, 3).reshape(b, self.vn, d * k)        # D-major, K fastest
        key = self.convK((src[:, :n - t] / 1000.0).transpose(1, 2))     # (B, d, vn)
        query = self.convQ((src[:, n - m:] / 1000.0).transpose(1, 2))   # (B, d, 1)
        score = torch.matmul(query.transpose(1, 2), key) + 1e-15        # (B, 1, vn)
        att = score / torch.sum(score, dim=2, keepdim=True)
        u = torch.matmul(att, value).reshape(b, d, k)                   # (B, D, K)
        pad = torch.index_select(src, 1, self.pad_idx)                  # (B, L, D)
        if self.future_pad != "last":
            v = src[:, n - 1:n] - src[:, n - 2:n - 1]                   # (B, 1, D)
            if self.future_pad == "velocity":
                pad = pad + self.pad_steps * v
            else:
                if self.future_pad in ("mean_hips_velocity", *self.REPLAY_PADS):
                    span = self.HIPS_MEAN_FRAMES
                    mean = (src[:, n - 1:n] - src[:, n - 1 - span:n - span]) / span
                    v_hips = torch.index_select(mean, 2, self.pad_hips)
                else:
                    v_hips = torch.index_select(v, 2, self.pad_hips)
                pad = pad + self.pad_steps * v_hips + self.pad_damped * (v - v_hips)
                if self.future_pad in self.REPLAY_PADS:
                    pad = self._previous_cycle(src, pad)
        pad_dct = torch.matmul(self.dct, pad).transpose(1, 2)           # (B, D, K)
        feats = torch.cat((pad_dct, u), dim=2)                          # (B, D, 2K)
        if self.w2_proj is not None:                                    # (B, D/2 + r, 2K)
            half = d // 2
            feats = torch.cat((feats[:, :half], torch.matmul(self.w2_proj, feats[:, half:])),
                              dim=1)
        g = self.gcn(feats)[:, :, :k]                                   # (B, nodes, K)
        return torch.matmul(self.idct, g.transpose(1, 2))               # (B, L, nodes)


    def _previous_cycle(self, src, pad):
        """``pad`` (B, L, D) with W1's future motion relative to the hips mixed with the
        previous cycle's (W2's last T + 1 frames), turned from that cycle's heading to W1's
        last pose's (+Z: the model frame); see the class doc."""
        b, n, t, half = src.shape[0], self.N, self.T, self.D // 2
        prev = src[:, n - 1 - t:, half:].reshape(b, t + 1, half // 3, 3)
        hips_too = self.future_pad in ("previous_cycle_hips", "gated_cycle")
        rel = prev if hips_too else prev - prev[:, :, :1]
        disp = rel[:, 1:] - rel[:, :1]                                  # (B, T, J, 3)
        hl, hr, sl, sr = self.HEADING_JOINTS
        p0 = prev[:, 0]
        across = p0[:, hl] - p0[:, hr] + p0[:, sl] - p0[:, sr]          # (B, 3)
        fx, fz = -across[:, 2], across[:, 0]
        norm = torch.sqrt(fx * fx + fz * fz) + 1e-6
        c, s = (fz / norm).reshape(b, 1, 1), (fx / norm).reshape(b, 1, 1)
        x, y, z = disp[..., 0], disp[..., 1], disp[..., 2]
        turned = torch.stack((c * x - s * z, y, s * x + c * z), dim=-1).reshape(b, t, half)
        last = src[:, n - 1:n, :half]
        if hips_too:                                  # the hips' path turned as well
            replay = last + turned
        else:
            hips = torch.index_select(pad[:, self.M:, :half], 2, self.pad_hips[:half])
            replay = hips + (last - torch.index_select(last, 2, self.pad_hips[:half])) + turned
        future = pad[:, self.M:, :half]
        share = self.pad_replay[self.M:]
        if self.future_pad == "gated_cycle":
            share = share * self._periodic_gate(src)
        mixed = future + share * (replay - future)
        return torch.cat((torch.cat((pad[:, :self.M, :half], mixed), dim=1), pad[:, :, half:]),
                         dim=2)


    def _periodic_gate(self, src):
        """(B, 1, 1) in [0, 1]: 1 for motion whose last 10 poses repeat the previous cycle's
        (W2 frames N-T-10 .. N-T-1) to within GATE_LEG[0] leg lengths about the hips, 0 beyond
        GATE_LEG[1]."""
        b, n, t, half = src.shape[0], self.N, self.T, self.D // 2
        now = src[:, n - 10:, :half].reshape(b, 10, half // 3, 3)
        before = src[:, n - t - 10:n - t, half:].reshape(b, 10, half // 3, 3)
        d = (now - now[:, :, :1]) - (before - before[:, :, :1])
        score = torch.sqrt((d * d).sum(-1) + 1e-12).mean(dim=(1, 2))          # (B,) mm
        last = now[:, -1]
        leg = sum(torch.sqrt(((last[:, j] - last[:, i]) ** 2).sum(-1) + 1e-12)
                  for i, j in self.LEG_BONES) / 2.0
        lo, hi = self.GATE_LEG
        gate = torch.clamp((hi - score / leg) / (hi - lo), 0.0, 1.0)
        return gate.reshape(b, 1, 1)


class FutureHead(nn.Module):
    """Export wrapper: the T predicted frames of the first ``out_features`` channels."""

    def __init__(self, model, out_features):
        super().__init__()
        self.model, self.out = model, out_features

    def forward(self, x):
        return self.model(x)[:, self.model.M:, :self.out]


def dual_window_state(single_state, dual_model):
    """Weights for ``dual_model`` (2D channels) that reproduce a single-window model on W1.

    The single-window (HistRep) state's encoders read only W1's channels (W2's conv weights
    are zero), its adjacency fills the W1 and the W2 diagonal blocks (no cross-window edges
    yet) and its batch-norm statistics serve both halves (a smaller second-window branch
    gets their first rows, and its projection keeps ``dual_model``'s own initial values). The first D output channels of the
    result then equal the single-window model's output exactly (eval mode), so fine-tuning
    starts at the baseline and learns how far to use the history window.
    """
    out = {}
    for name, target in dual_model.state_dict().items():
        src = single_state.get(name)
        if src is None and name == "w2_proj":
            out[name] = target.clone()
        elif src is None:
            raise ValueError(f"{name}: not in the single-window state")
        elif src.shape == target.shape:
            out[name] = src.clone()
        elif src.dim() == 3 and target.shape[1] == 2 * src.shape[1]:     # conv (d, D, k)
            out[name] = torch.cat((src, torch.zeros_like(src)), dim=1)
        elif (src.dim() == 2 and target.shape[0] == target.shape[1]
              and src.shape[0] == src.shape[1] < target.shape[0] <= 2 * src.shape[0]):
            extra = target.shape[0] - src.shape[0]                          # adjacency
            out[name] = torch.block_diag(src, src[:extra, :extra])
        elif src.dim() == 1 and src.shape[0] < target.shape[0] <= 2 * src.shape[0]:
            out[name] = torch.cat((src, src[:target.shape[0] - src.shape[0]]))  # BN node x feat
        else:
            raise ValueError(f"{name}: cannot widen {tuple(src.shape)} to {tuple(target.shape)}")
    return out


def count_parameters(model):
    return sum(p.numel() for p in model.parameters())


def load_checkpoint(path):
    """A checkpoint written by train.py, read with ``weights_only=True`` (no code in an
    untrusted file can run); ValueError in one line when it is not one."""
    import pickle
    try:
        state = torch.load(path, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"{path} is not a readable DeFT-Net checkpoint ({first})") from None
    if not isinstance(state, dict) or "state_dict" not in state:
        raise ValueError(f"{path} is not a DeFT-Net checkpoint (no state_dict)")
    return state

