"""The TrajAirNet model family, batched over windows with padded, masked agents.

The `paper` configuration is the reference TrajAirNet (castacks/trajairnet, semantics in
docs/reference/trajairnet.md 1.3) with the same module names, so a state_dict of the
original code loads strictly and gives the same outputs. The family (prompts/interfaces.md):

* TCN encoder over the 11 observed points (weight-normed causal dilated convs, ReLU inside,
  tanh(out + res) per block, 1x1 downsample where channels change), flattened channel-major;
* wind: Conv1d(2->1, k=2) -> Linear(10->W) -> ReLU;
* GAT over agents: H heads of F with ELU, concatenated, output layer to gat_in, tanh;
  `softmax = dim0` (the reference quirk: normalised over the source i for every j) or `row`
  (a per-row softmax over neighbours j); padded agents masked in both;
* decoder: cat(z, c) -> MLP (tanh) -> 3 x P -> Linear(P->12) -> Verlet from obs[0], obs[10];
  `latent = cvae` (z ~ N(0, I), CVAE encoder for training) or `modes` (K learned z vectors);
* `frame = absolute` (raw runway-frame km) or `agent` (per-agent translation to the last
  observed point and rotation of x10 - x0 onto +x, the absolute last position appended as 3
  constant input channels, predictions mapped back).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

OBS_LEN = 11
N_PRED = 12


@dataclass
class ModelConfig:
    tcn_channels: list = field(default_factory=lambda: [256, 256, 12])
    tcn_kernel: int = 4
    dropout: float = 0.05
    wind_out: int = 7
    gat_heads: int = 16
    gat_hidden: int = 256
    gat_alpha: float = 0.2
    softmax: str = "dim0"  # dim0 | row
    latent: str = "cvae"  # cvae | modes
    z_dim: int = 128
    n_modes: int = 5
    # latent = modes: a linear head scoring every agent's modes; the K futures of `samples`
    # are then each agent's K most probable modes (n_modes may exceed K), trained by
    # cross-entropy against the agent's best mode (fit --mode-weight). `mode_score` says
    # from what: "condition" (the agent's condition c, one logit per mode) or "decoder"
    # (each mode's own decoder output, the 3 x mlp_p features its trajectory is made of,
    # one logit each: the head sees the future it scores).
    mode_head: bool = False
    mode_score: str = "condition"  # condition | decoder
    decoder_hidden: list = field(default_factory=lambda: [128, 128])
    mlp_p: int = 32
    cvae_encoder_hidden: list = field(default_factory=lambda: [128, 128])
    frame: str = "absolute"  # absolute | agent
    max_agents: int = 5
    # Modules of the reference that the forward pass never uses (gat.bn1, cvae.linear):
    # kept only so that a reference state_dict loads strictly.
    reference_extras: bool = False

    def __post_init__(self) -> None:
        if self.softmax not in ("dim0", "row"):
            raise ValueError(f"softmax must be dim0 or row, not {self.softmax!r}")
        if self.latent not in ("cvae", "modes"):
            raise ValueError(f"latent must be cvae or modes, not {self.latent!r}")
        if self.frame not in ("absolute", "agent"):
            raise ValueError(f"frame must be absolute or agent, not {self.frame!r}")
        if self.tcn_channels[-1] < 1 or self.n_modes < 1 or self.max_agents < 1:
            raise ValueError("dims must be positive")
        if self.mode_head and self.latent != "modes":
            raise ValueError("mode_head needs latent = modes")
        if self.mode_score not in ("condition", "decoder"):
            raise ValueError(f"mode_score must be condition or decoder, not {self.mode_score!r}")

    @property
    def input_channels(self) -> int:
        return 3 if self.frame == "absolute" else 6

    @property
    def gat_in(self) -> int:
        return self.tcn_channels[-1] * OBS_LEN + self.wind_out

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @staticmethod
    def from_dict(d: dict) -> "ModelConfig":
        return ModelConfig(**d)


CONFIGS = {
    # The reference TrajAirNet (train.py defaults).
    "paper": ModelConfig(reference_extras=True),
    # Cortex-M4 sized: learned modes, row softmax, agent frame.
    "m4": ModelConfig(
        tcn_channels=[96, 96, 12],
        gat_heads=4,
        gat_hidden=64,
        softmax="row",
        latent="modes",
        z_dim=16,
        n_modes=5,
        decoder_hidden=[192, 192],
        mlp_p=32,
        frame="agent",
    ),
    # m4 with a wider decoder: the long stride-1 run on all train parts (issue 17).
    "edge": ModelConfig(
        tcn_channels=[96, 96, 12],
        gat_heads=4,
        gat_hidden=64,
        softmax="row",
        latent="modes",
        z_dim=16,
        n_modes=5,
        decoder_hidden=[256, 256],
        mlp_p=32,
        frame="agent",
    ),
    # edge, wider (issue 17): the STM32F405 budget left room (edge-a: 19 % of the
    # instructions, 546 KB of the 1 MiB flash), so 1.7x the parameters (611,276).
    "edge-w": ModelConfig(
        tcn_channels=[128, 128, 16],
        gat_heads=4,
        gat_hidden=96,
        softmax="row",
        latent="modes",
        z_dim=16,
        n_modes=5,
        decoder_hidden=[320, 320],
        mlp_p=32,
        frame="agent",
    ),
    # Tiny configuration for tests, golden vectors and the CI smoke run.
    "tiny": ModelConfig(
        tcn_channels=[8, 8, 4],
        gat_heads=2,
        gat_hidden=8,
        softmax="row",
        latent="modes",
        z_dim=4,
        n_modes=3,
        decoder_hidden=[16],
        mlp_p=8,
        frame="agent",
        wind_out=3,
    ),
    # Tiny, with the paper's flags (cvae, dim0 softmax, absolute frame), for format tests.
    "tiny_cvae": ModelConfig(
        tcn_channels=[8, 8, 4],
        gat_heads=2,
        gat_hidden=8,
        softmax="dim0",
        latent="cvae",
        z_dim=6,
        decoder_hidden=[16],
        cvae_encoder_hidden=[16],
        mlp_p=8,
        frame="absolute",
        wind_out=3,
    ),
}
# edge-w with 10 modes and a mode-probability head (issue 17): each agent's 5 most probable
# of 10 hypotheses, instead of 5 fixed ones. The pooled best of an ensemble's 30 futures was
# 0.29/0.44 km against one model's 0.39/0.70 (README): more hypotheses help if something
# picks among them.
# edge-w with 1.5x the TCN's last channels (24 x 11 time steps into the GAT instead of 16 x
# 11): is the history's summary the bottleneck? 741,796 parameters (32 channels would be
# 872,828, past the receiver's flash). The core's GAT capacities would have to grow for it:
# 271 inputs an agent against MAX_GAT_WIDTH's 184 on the MCU, 256 on a host.
CONFIGS["edge-wb"] = dataclasses.replace(CONFIGS["edge-w"], tcn_channels=[128, 128, 24])
CONFIGS["edge-wp"] = dataclasses.replace(CONFIGS["edge-w"], n_modes=10, mode_head=True)
# edge-wp with each mode scored from its own decoder output (edge-wp's head, on the
# condition alone, ranked the 10 modes little better than chance).
CONFIGS["edge-wd"] = dataclasses.replace(CONFIGS["edge-wp"], mode_score="decoder")
# Tiny with the mode head (6 modes, 3 taken), for its tests.
CONFIGS["tiny_head"] = dataclasses.replace(CONFIGS["tiny"], n_modes=6, mode_head=True)
CONFIGS["tiny_head_decoder"] = dataclasses.replace(CONFIGS["tiny_head"], mode_score="decoder")


class WeightNormConv1d(nn.Module):
    """Conv1d with the reference's weight norm: w = g * v / ||v|| per output channel (dim 0).

    Parameters are named weight_g / weight_v / bias as `torch.nn.utils.weight_norm` names them
    in the reference's PyTorch 1.9 checkpoints."""

    def __init__(self, c_in: int, c_out: int, kernel: int, dilation: int) -> None:
        super().__init__()
        conv = nn.Conv1d(c_in, c_out, kernel, dilation=dilation)
        self.dilation = dilation
        self.padding = (kernel - 1) * dilation
        v = conv.weight.data.normal_(0, 0.1)
        self.weight_v = nn.Parameter(v.clone())
        self.weight_g = nn.Parameter(v.flatten(1).norm(dim=1).reshape(-1, 1, 1).clone())
        self.bias = nn.Parameter(conv.bias.data.clone())

    def folded_weight(self) -> torch.Tensor:
        v = self.weight_v
        return self.weight_g * v / v.flatten(1).norm(dim=1).reshape(-1, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # Causal: left padding of (k-1)*d equals the reference's symmetric padding + chomp.
        return F.conv1d(F.pad(x, (self.padding, 0)), self.folded_weight(), self.bias, dilation=self.dilation)


class Identity(nn.Module):
    def forward(self, x):
        return x


class TemporalBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, kernel: int, dilation: int, dropout: float) -> None:
        super().__init__()
        self.conv1 = WeightNormConv1d(c_in, c_out, kernel, dilation)
        self.chomp1 = Identity()
        self.relu1 = nn.ReLU()
        self.dropout1 = nn.Dropout(dropout)
        self.conv2 = WeightNormConv1d(c_out, c_out, kernel, dilation)
        self.chomp2 = Identity()
        self.relu2 = nn.ReLU()
        self.dropout2 = nn.Dropout(dropout)
        # Same layout as the reference, whose state_dict therefore holds every conv twice
        # (conv1.* and net.0.*, conv2.* and net.4.*).
        self.net = nn.Sequential(
            self.conv1, self.chomp1, self.relu1, self.dropout1, self.conv2, self.chomp2, self.relu2, self.dropout2
        )
        self.downsample = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else None
        if self.downsample is not None:
            self.downsample.weight.data.normal_(0, 0.01)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        res = x if self.downsample is None else self.downsample(x)
        return torch.tanh(self.net(x) + res)


class TemporalConvNet(nn.Module):
    def __init__(self, c_in: int, channels: list, kernel: int, dropout: float) -> None:
        super().__init__()
        blocks = []
        for i, c_out in enumerate(channels):
            blocks.append(TemporalBlock(c_in if i == 0 else channels[i - 1], c_out, kernel, 2**i, dropout))
        self.network = nn.Sequential(*blocks)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.network(x)


class GraphAttentionLayer(nn.Module):
    """h = X W (W stored (in, out)); e_ij = LeakyReLU(a[:F].h_i + a[F:].h_j)."""

    def __init__(self, f_in: int, f_out: int, alpha: float) -> None:
        super().__init__()
        self.W = nn.Parameter(torch.empty(f_in, f_out))
        nn.init.xavier_uniform_(self.W, gain=1.414)
        self.a = nn.Parameter(torch.empty(2 * f_out, 1))
        nn.init.xavier_uniform_(self.a, gain=1.414)
        self.alpha = alpha

    def forward(self, x: torch.Tensor, mask: torch.Tensor, softmax: str) -> torch.Tensor:
        """x (B, A, f_in), mask (B, A) bool -> (B, A, f_out)."""
        h = x @ self.W
        f = h.shape[-1]
        src = h @ self.a[:f, 0]  # (B, A): term of row i
        dst = h @ self.a[f:, 0]  # (B, A): term of column j
        e = F.leaky_relu(src[:, :, None] + dst[:, None, :], self.alpha)  # (B, i, j)
        neg = torch.finfo(e.dtype).min
        if softmax == "dim0":
            # Reference quirk: normalised over i for every column j.
            att = torch.softmax(e.masked_fill(~mask[:, :, None], neg), dim=1)
        else:
            att = torch.softmax(e.masked_fill(~mask[:, None, :], neg), dim=2)
        att = att * mask[:, None, :]  # padded sources j contribute nothing
        return att @ h


class GAT(nn.Module):
    def __init__(self, f_in: int, hidden: int, f_out: int, alpha: float, heads: int, extras: bool) -> None:
        super().__init__()
        self.heads = heads
        for i in range(heads):
            self.add_module(f"attention_{i}", GraphAttentionLayer(f_in, hidden, alpha))
        self.out_att = GraphAttentionLayer(hidden * heads, f_out, alpha)
        if extras:
            self.bn1 = nn.BatchNorm1d(f_out)

    def forward(self, x: torch.Tensor, mask: torch.Tensor, softmax: str) -> torch.Tensor:
        x = torch.cat([F.elu(getattr(self, f"attention_{i}")(x, mask, softmax)) for i in range(self.heads)], dim=-1)
        return torch.tanh(self.out_att(x, mask, softmax))


class MLP(nn.Module):
    """Linear layers named MLP.L0, MLP.L1, ... as the reference CVAE."""

    def __init__(self, sizes: list, act: str) -> None:
        super().__init__()
        self.MLP = nn.Sequential()
        for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
            self.MLP.add_module(f"L{i}", nn.Linear(a, b))
            self.MLP.add_module(f"A{i}", nn.ReLU() if act == "relu" else nn.Tanh())

    def forward(self, x):
        return self.MLP(x)


class Encoder(nn.Module):
    def __init__(self, sizes: list, latent: int) -> None:
        super().__init__()
        self.MLP = MLP(sizes, "relu").MLP
        self.linear_means = nn.Linear(sizes[-1], latent)
        self.linear_log_var = nn.Linear(sizes[-1], latent)

    def forward(self, x):
        x = self.MLP(x)
        return self.linear_means(x), self.linear_log_var(x)


class LatentHead(nn.Module):
    """The reference `cvae` module: decoder (and encoder when latent = cvae)."""

    def __init__(self, cfg: ModelConfig, y_features: int) -> None:
        super().__init__()
        cond = 2 * cfg.gat_in
        if cfg.latent == "cvae":
            self.encoder = Encoder([y_features + cond] + list(cfg.cvae_encoder_hidden), cfg.z_dim)
        self.decoder = MLP([cfg.z_dim + cond] + list(cfg.decoder_hidden) + [3 * cfg.mlp_p], "tanh")
        if cfg.reference_extras:
            self.linear = nn.Linear(cfg.z_dim, cond)


def verlet(acc: torch.Tensor, x0: torch.Tensor, x10: torch.Tensor) -> torch.Tensor:
    """acc (..., 12, 3) on the 10 s grid -> positions (..., 12, 3) (reference acc_to_abs)."""
    out = []
    prev2, prev1 = x0, x10
    for k in range(acc.shape[-2]):
        p = 2 * prev1 - prev2 + acc[..., k, :]
        out.append(p)
        prev2, prev1 = prev1, p
    return torch.stack(out, dim=-2)


def agent_frame(obs: torch.Tensor):
    """Per-agent translation + rotation about z. obs (..., 11, 3) -> (origin (..., 3), cos, sin).

    Rotation R maps x10 - x0 (horizontal part) onto +x; an agent with no horizontal
    displacement keeps the identity rotation."""
    d = obs[..., 10, :2] - obs[..., 0, :2]
    n = d.norm(dim=-1)
    safe = n >= 1e-6  # docs/model-format.md 4.8: r < 1e-6 keeps the identity
    c = torch.where(safe, d[..., 0] / n.clamp_min(1e-9), torch.ones_like(n))
    s = torch.where(safe, d[..., 1] / n.clamp_min(1e-9), torch.zeros_like(n))
    return obs[..., 10, :], c, s


def rotate_xy(v: torch.Tensor, c: torch.Tensor, s: torch.Tensor, inverse: bool = False) -> torch.Tensor:
    """Rotate the first two components of v (..., T, C>=2) by -angle (to agent frame) or +angle."""
    c, s = c[..., None], s[..., None]
    if inverse:
        s = -s
    x, y = v[..., 0], v[..., 1]
    xr = c * x + s * y
    yr = -s * x + c * y
    return torch.cat([xr[..., None], yr[..., None], v[..., 2:]], dim=-1)


def real_slots(mask: torch.Tensor):
    """mask (B, A) -> (idx, src): `idx` (N,) the flat indices of the real agents, and `src`
    (B*A,) for every slot the row of the packed (N, ...) tensor it takes: its own when real,
    else its window's first agent's (what `pad_windows` repeats into the padding)."""
    b, a = mask.shape
    flat = mask.reshape(-1)
    idx = flat.nonzero().squeeze(1)
    pos = (torch.cumsum(flat.long(), 0) - 1).clamp_min(0)
    first = (torch.arange(b, device=mask.device) * a).repeat_interleave(a)
    return idx, torch.where(flat, pos, pos[first])


class TrajAirNet(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        # The per-agent parts (TCN, wind context, decoder) run on the real agents only, the
        # padding taking its window's first agent's results: the public windows hold 1.4
        # agents on average padded to 5, so that is 3.5x less of the work (a step of 64
        # windows took 227 ms padded to 5 agents, 102 ms at 2). Real agents' outputs do
        # not change (the GAT masks the padding; tests/test_model_packing.py). False: the
        # padded computation, for that test.
        self.pack_agents = True
        k = cfg.tcn_kernel
        self.tcn_encoder_x = TemporalConvNet(cfg.input_channels, cfg.tcn_channels, k, cfg.dropout)
        if cfg.latent == "cvae":
            self.tcn_encoder_y = TemporalConvNet(cfg.input_channels, cfg.tcn_channels, k, cfg.dropout)
        self.cvae = LatentHead(cfg, cfg.tcn_channels[-1] * N_PRED)
        self.gat = GAT(cfg.gat_in, cfg.gat_hidden, cfg.gat_in, cfg.gat_alpha, cfg.gat_heads, cfg.reference_extras)
        self.linear_decoder = nn.Linear(cfg.mlp_p, N_PRED)
        self.context_conv = nn.Conv1d(2, 1, 2)
        self.context_linear = nn.Linear(OBS_LEN - 1, cfg.wind_out)
        self.linear_decoder.weight.data.normal_(0, 0.05)
        self.context_linear.weight.data.normal_(0, 0.05)
        self.context_conv.weight.data.normal_(0, 0.1)
        if cfg.latent == "modes":
            # Spread-out initial modes so they start as distinct hypotheses.
            self.modes = nn.Parameter(torch.randn(cfg.n_modes, cfg.z_dim))
        if cfg.mode_head and cfg.mode_score == "decoder":
            self.mode_logits = nn.Linear(3 * cfg.mlp_p, 1)
        elif cfg.mode_head:
            self.mode_logits = nn.Linear(2 * cfg.gat_in, cfg.n_modes)

    # -- encoder -----------------------------------------------------------------------
    def _inputs(self, obs: torch.Tensor, wind: torch.Tensor):
        """Model-frame TCN input (B, A, C, 11) and wind (B, A, 2, 11), plus the frame."""
        if self.cfg.frame == "absolute":
            return obs.transpose(-1, -2), wind.transpose(-1, -2), None
        origin, c, s = agent_frame(obs)
        local = rotate_xy(obs - origin[..., None, :], c, s)
        wind_local = rotate_xy(wind, c, s)
        absolute = origin[..., None, :].expand_as(obs)
        x = torch.cat([local, absolute], dim=-1)
        return x.transpose(-1, -2), wind_local.transpose(-1, -2), (origin, c, s, local)

    def encode(self, obs: torch.Tensor, wind: torch.Tensor, mask: torch.Tensor):
        """obs (B, A, 11, 3), wind (B, A, 11, 2), mask (B, A) -> condition c (B, A, 2*gat_in)."""
        b, a = obs.shape[:2]
        x, w, frame = self._inputs(obs, wind)
        x, w = x.reshape(b * a, x.shape[-2], OBS_LEN), w.reshape(b * a, 2, OBS_LEN)
        packed = self.pack_agents and bool(mask.any())
        if packed:
            idx, src = real_slots(mask)
            x, w = x[idx], w[idx]
        tcn = self.tcn_encoder_x(x).reshape(x.shape[0], -1)
        ctx = F.relu(self.context_linear(self.context_conv(w))).reshape(w.shape[0], -1)
        enc = torch.cat([tcn, ctx], dim=-1)
        enc = (enc[src] if packed else enc).reshape(b, a, -1)
        gat = self.gat(enc, mask, self.cfg.softmax)
        return torch.cat([enc, gat], dim=-1), frame

    # -- decoder -----------------------------------------------------------------------
    def decode(self, z: torch.Tensor, c: torch.Tensor, obs: torch.Tensor, frame, mask=None, features: bool = False):
        """z broadcastable to (..., B, A, Z), c (B, A, 2*gat_in) -> positions (..., B, A, 12, 3),
        with `features` also the decoder outputs (..., B, A, 3*mlp_p) as a pair.
        With `mask` (B, A) (and `pack_agents`), only the real agents are decoded and each
        padded slot repeats its window's first agent."""
        shape = torch.broadcast_shapes(z.shape[:-1], c.shape[:-1])
        packed = mask is not None and self.pack_agents and bool(mask.any()) and c.dim() == 3
        if packed:
            b, a = mask.shape
            lead = shape[:-2]
            idx, src = real_slots(mask)
            pick = lambda t: t.reshape(b * a, *t.shape[2:])[idx]  # noqa: E731
            z = z.expand(*shape, z.shape[-1]).reshape(*lead, b * a, z.shape[-1])[..., idx, :]
            c, obs = pick(c), pick(obs)
            frame = None if frame is None else tuple(pick(t) for t in frame)
            shape = (*lead, len(idx))
        h = self.cvae.decoder(torch.cat([z.expand(*shape, z.shape[-1]), c.expand(*shape, c.shape[-1])], dim=-1))
        acc = self.linear_decoder(h.reshape(*shape, 3, self.cfg.mlp_p)).transpose(-1, -2)  # (..., 12, 3)
        if frame is None:
            out = verlet(acc, obs[..., 0, :], obs[..., 10, :])
        else:
            origin, cos, sin, local = frame
            out = rotate_xy(verlet(acc, local[..., 0, :], local[..., 10, :]), cos, sin, inverse=True) + origin[..., None, :]
        if packed:
            out = out[..., src, :, :].reshape(*lead, b, a, N_PRED, 3)
            if features:
                h = h[..., src, :].reshape(*lead, b, a, h.shape[-1])
        return (out, h) if features else out

    def mode_logits_of(self, c: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """The head's logits (B, A, K) from the condition c (B, A, .) or every mode's decoder
        output h (K, B, A, 3*mlp_p), as `mode_score` says."""
        if self.cfg.mode_score == "decoder":
            return self.mode_logits(h).squeeze(-1).permute(1, 2, 0)
        return self.mode_logits(c)

    def forward(self, obs, wind, mask, pred=None):
        """The training pass (what DistributedDataParallel wraps): every mode's futures
        (K, B, A, 12, 3) for latent = modes, with the mode logits (B, A, K) as a pair when
        the config has the mode head; (recon, mu, logvar) from the posterior for cvae."""
        if self.cfg.latent == "modes":
            c, frame = self.encode(obs, wind, mask)
            if self.cfg.mode_head:
                futures, h = self.decode(self.modes[:, None, None, :], c, obs, frame, mask, features=True)
                return futures, self.mode_logits_of(c, h)
            return self.decode(self.modes[:, None, None, :], c, obs, frame, mask)
        return self.cvae_forward(obs, wind, pred, mask)

    def predict(self, obs, wind, mask, z: torch.Tensor) -> torch.Tensor:
        """z (K, Z): one z per sample shared by every agent -> (K, B, A, 12, 3)."""
        c, frame = self.encode(obs, wind, mask)
        return self.decode(z[:, None, None, :], c, obs, frame, mask)

    def samples(self, obs, wind, mask, k: int, generator: torch.Generator | None = None) -> torch.Tensor:
        if self.cfg.latent == "modes" and self.cfg.mode_head:
            # sample i is each agent's i-th most probable mode (ties: the lower mode)
            c, frame = self.encode(obs, wind, mask)
            if self.cfg.mode_score == "decoder":
                every, h = self.decode(self.modes[:, None, None, :], c, obs, frame, mask, features=True)
                logits = self.mode_logits_of(c, h)
            else:
                logits = self.mode_logits(c)  # (B, A, M)
            order = torch.sort(logits, dim=-1, descending=True, stable=True).indices[..., :k]  # (B, A, k)
            if self.cfg.mode_score == "decoder":
                pick = order.permute(2, 0, 1)[..., None, None].expand(k, *order.shape[:2], N_PRED, 3)
                return every.gather(0, pick)
            z = self.modes[order].permute(2, 0, 1, 3)  # (k, B, A, Z)
            return self.decode(z, c, obs, frame, mask)
        if self.cfg.latent == "modes":
            return self.predict(obs, wind, mask, self.modes[:k])
        # As test.py: per window, k draws of z ~ N(0, I), each shared by the window's agents.
        z = torch.randn(k, obs.shape[0], self.cfg.z_dim, generator=generator, dtype=obs.dtype)
        c, frame = self.encode(obs, wind, mask)
        return self.decode(z[:, :, None, :], c, obs, frame, mask)

    def cvae_forward(self, obs, wind, pred, mask):
        """Training pass of the CVAE: z from the encoder's posterior, per agent."""
        c, frame = self.encode(obs, wind, mask)
        b, a = obs.shape[:2]
        if frame is None:
            y = pred.transpose(-1, -2)
        else:
            origin, cos, sin, _ = frame
            y_local = rotate_xy(pred - origin[..., None, :], cos, sin)
            y = torch.cat([y_local, origin[..., None, :].expand_as(pred)], dim=-1).transpose(-1, -2)
        hy = self.tcn_encoder_y(y.reshape(b * a, y.shape[-2], N_PRED)).reshape(b, a, -1)
        mu, logvar = self.cvae.encoder(torch.cat([hy, c], dim=-1))
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        return self.decode(z, c, obs, frame, mask), mu, logvar


def parameter_count(model: nn.Module, inference_only: bool = True) -> int:
    """Parameters on the inference path (no TCN_y, CVAE encoder or unused reference modules)."""
    total = 0
    for name, p in model.named_parameters():
        if inference_only and (
            name.startswith(("tcn_encoder_y.", "cvae.encoder.", "cvae.linear.", "gat.bn1."))
        ):
            continue
        total += p.numel()
    return total


def build(cfg: ModelConfig, seed: int = 0) -> TrajAirNet:
    torch.manual_seed(seed)
    return TrajAirNet(cfg)

