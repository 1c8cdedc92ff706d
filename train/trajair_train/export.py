"""Post-training int8 quantisation and the `.tjq8` model file of docs/model-format.md (v2;
v1 is still written by `write_model_file(..., version=1)` and read).

TFLite-style scheme as that document fixes it: per-output-channel symmetric int8 weights with
the input scales folded in (section 4.1), int32 biases, per-tensor asymmetric activations
(per channel for the model inputs) calibrated by min/max over training windows, 256-entry
lookup tables for tanh / ELU, single-rounding requantisation, linear_decoder read out in mm.

`IntegerGraph` also simulates the integer pipeline (sections 4.3-4.8) in numpy so the
exporter can report the int8 model's ADE and write `int8_pred` golden vectors. Every product
is exact: int8 x int8 sums are far below 2**53, so float64 matmuls of integer-valued arrays
are exact integers. One approximation: the attention softmax is computed in float from the
integer logits and rounded to Q15, where the Rust core uses the TFLM fixed-point algorithm.
"""

from __future__ import annotations

import json
import math
import os
import struct
import zlib

import numpy as np
import torch

from .model import OBS_LEN, N_PRED, TrajAirNet

MAGIC = b"TRJAIRQ8"
VERSION = 2  # written by default: the TCN conv weights tap-major (format section 9)
VERSIONS = (1, 2)  # read
HEADER_FMT = "<8sHHIIIII6H8H10H8H2Hf24x"
ENTRY_FMT = "<64sBBH4IIIfi"
DTYPES = {np.dtype(np.int8): 1, np.dtype(np.int32): 2, np.dtype(np.float32): 3, np.dtype(np.uint8): 4}
DTYPE_CODES = {v: k for k, v in DTYPES.items()}
MM = 1e-6  # km per position unit of the integer Verlet


class ModelFileError(ValueError):
    """A `.tjq8` file that does not follow docs/model-format.md."""


# --- fixed-point primitives (docs/model-format.md 4.1) ---------------------------------------


def quantize_multiplier(real: float):
    if real == 0.0:
        return 0, 0
    if real < 0 or not math.isfinite(real):
        raise ValueError(f"multiplier must be finite and >= 0, got {real}")
    mant, exp = math.frexp(real)
    m = int(round(mant * (1 << 31)))
    if m == (1 << 31):
        m //= 2
        exp += 1
    if exp < -31:
        return 0, 0
    if exp > 30:
        raise ValueError(f"multiplier {real} >= 2**30 is not representable")
    return m, exp


def requant(x, m, shift):
    """R(x, M, shift): (x*M + 2**(30-shift)) >> (31-shift), saturated to i32. Exact (Python
    ints through numpy object arrays would be slow; x*M < 2**62 holds for |x| < 2**31)."""
    x = np.asarray(x, dtype=np.int64)
    m = np.asarray(m, dtype=np.int64)
    shift = np.asarray(shift, dtype=np.int64)
    if np.any(np.abs(x) >= (1 << 31)):
        x = np.clip(x, -(1 << 31), (1 << 31) - 1)
    out = (x * m + (np.int64(1) << (30 - shift))) >> (31 - shift)
    return np.clip(out, -(1 << 31), (1 << 31) - 1)


def round_half_away(v):
    v = np.asarray(v, dtype=np.float64)
    return np.sign(v) * np.floor(np.abs(v) + 0.5)


def quantize_input(v, scale, zp):
    return np.clip(round_half_away(v / scale) + zp, -128, 127).astype(np.int64)


def act_qparams(lo: float, hi: float):
    """Asymmetric int8 (scale, zero point) covering [lo, hi] and 0."""
    lo, hi = min(float(lo), 0.0), max(float(hi), 0.0)
    if hi - lo < 1e-8:
        hi = lo + 1e-8
    s = (hi - lo) / 255.0
    zp = int(np.clip(round(-128 - lo / s), -128, 127))
    return s, zp


def quantize_weight(w_fold: np.ndarray, bias: np.ndarray):
    """Per output channel (axis 0) symmetric int8 and int32 bias (section 4.1)."""
    flat = w_fold.reshape(w_fold.shape[0], -1)
    sigma = np.abs(flat).max(1) / 127.0
    sigma = np.where(sigma > 0, sigma, 1.0)
    wq = np.clip(np.round(w_fold / sigma.reshape((-1,) + (1,) * (w_fold.ndim - 1))), -127, 127).astype(np.int8)
    bq = np.clip(np.round(bias / sigma), -(2**31), 2**31 - 1).astype(np.int32)
    return wq, bq, sigma


def make_lut(f, s_in, zp_in, s_out, zp_out) -> np.ndarray:
    q = np.arange(256)
    q = np.where(q < 128, q, q - 256)
    y = f((q - zp_in) * s_in)
    return np.clip(np.round(y / s_out) + zp_out, -128, 127).astype(np.int8)


def elu(x):
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0)))


# --- model weights (float64, weight norm folded) --------------------------------------------


def float_weights(model: TrajAirNet) -> dict:
    sd = {k: v.detach().double().numpy() for k, v in model.state_dict().items()}
    out = {}
    for i, block in enumerate(model.tcn_encoder_x.network):
        p = f"tcn_encoder_x.network.{i}"
        for conv in ("conv1", "conv2"):
            out[f"{p}.{conv}.weight"] = getattr(block, conv).folded_weight().detach().double().numpy()
            out[f"{p}.{conv}.bias"] = sd[f"{p}.{conv}.bias"]
        if block.downsample is not None:
            out[f"{p}.downsample.weight"] = sd[f"{p}.downsample.weight"]
            out[f"{p}.downsample.bias"] = sd[f"{p}.downsample.bias"]
    for k, v in sd.items():
        if k.startswith(("context_", "gat.attention_", "gat.out_att", "cvae.decoder.", "linear_decoder.")):
            out[k] = v
    if model.cfg.latent == "modes":
        out["modes"] = sd["modes"]
    return out


def model_frame_inputs(cfg, obs, wind):
    """float64 obs (B, A, 11, 3), wind (B, A, 11, 2) -> TCN input (B, A, C0, 11),
    wind (B, A, 2, 11), Verlet anchors P0, P10 (B, A, 3) in the model's frame, and the frame."""
    if cfg.frame == "absolute":
        return obs.transpose(0, 1, 3, 2), wind.transpose(0, 1, 3, 2), obs[..., 0, :], obs[..., 10, :], None
    x10 = obs[..., 10, :]
    dx, dy = obs[..., 10, 0] - obs[..., 0, 0], obs[..., 10, 1] - obs[..., 0, 1]
    r = np.sqrt(dx**2 + dy**2)
    small = r < 1e-6
    c = np.where(small, 1.0, dx / np.where(small, 1.0, r))
    s = np.where(small, 0.0, dy / np.where(small, 1.0, r))
    rel = obs - x10[..., None, :]
    local = np.stack(
        [c[..., None] * rel[..., 0] + s[..., None] * rel[..., 1], -s[..., None] * rel[..., 0] + c[..., None] * rel[..., 1], rel[..., 2]],
        axis=-1,
    )
    wl = np.stack(
        [c[..., None] * wind[..., 0] + s[..., None] * wind[..., 1], -s[..., None] * wind[..., 0] + c[..., None] * wind[..., 1]],
        axis=-1,
    )
    x = np.concatenate([local, np.broadcast_to(x10[..., None, :], obs.shape)], axis=-1)
    return x.transpose(0, 1, 3, 2), wl.transpose(0, 1, 3, 2), local[..., 0, :], local[..., 10, :], (x10, c, s)


def frame_back(pred_local, frame):
    """(K, B, A, 12, 3) in the model frame -> runway frame."""
    if frame is None:
        return pred_local
    x10, c, s = frame
    c, s = c[None, ..., None], s[None, ..., None]
    x, y = pred_local[..., 0], pred_local[..., 1]
    return np.stack([c * x - s * y, s * x + c * y, pred_local[..., 2]], axis=-1) + x10[None, :, :, None, :]


def causal_conv(x, w, bias, dilation):
    """x (N, C, T), w (O, C, k) -> (N, O, T); terms before t = 0 are 0."""
    n, c, t = x.shape
    k = w.shape[2]
    # One GEMM per tap over all sequences and time steps: (O, C) @ (C, N*T).
    xt = np.ascontiguousarray(x.transpose(1, 0, 2))  # (C, N, T)
    out = np.broadcast_to(bias[:, None, None], (w.shape[0], n, t)).astype(np.float64).copy()
    for j in range(k):
        sh = (k - 1 - j) * dilation
        if sh >= t:
            continue
        prod = (w[:, :, j] @ xt.reshape(c, -1)).reshape(w.shape[0], n, t)
        out[:, :, sh:] += prod[:, :, : t - sh]
    return out.transpose(1, 0, 2)


def valid_conv(x, w, bias):
    k = w.shape[2]
    t = x.shape[2] - k + 1
    out = np.broadcast_to(bias[None, :, None], (x.shape[0], w.shape[0], t)).astype(np.float64).copy()
    for j in range(k):
        out += np.matmul(w[None, :, :, j], x[:, :, j : j + t])
    return out


def masked_softmax(logits, mask, mode):
    """logits (B, i, j) float -> attention (B, i, j), padded entries 0."""
    neg = -1e300
    if mode == "dim0":
        valid = mask[:, :, None] & np.ones_like(logits, dtype=bool)
        axis = 1
    else:
        valid = mask[:, None, :] & np.ones_like(logits, dtype=bool)
        axis = 2
    lg = np.where(valid, logits, neg)
    lg = lg - lg.max(axis=axis, keepdims=True)
    e = np.where(valid, np.exp(lg), 0.0)
    att = e / e.sum(axis=axis, keepdims=True)
    return att * mask[:, None, :] * mask[:, :, None]


def verlet_np(acc, p0, p10):
    out = np.zeros_like(acc)
    prev2, prev1 = p0, p10
    for k in range(acc.shape[-2]):
        p = 2 * prev1 - prev2 + acc[..., k, :]
        out[..., k, :] = p
        prev2, prev1 = prev1, p
    return out


class FloatGraph:
    """The inference graph in float64, op by op as the integer graph runs, recording the
    range of every activation the integer graph quantises (calibration)."""

    def __init__(self, model: TrajAirNet) -> None:
        self.cfg = model.cfg
        self.w = float_weights(model)
        self.ranges: dict = {}

    def note(self, name, v, mask=None, per_channel_axis=None):
        if mask is not None:
            v = v[mask]
        if v.size == 0:
            return
        if per_channel_axis is not None:
            axes = tuple(a for a in range(v.ndim) if a != per_channel_axis)
            lo, hi = v.min(axes), v.max(axes)
        else:
            lo, hi = v.min(), v.max()
        if name in self.ranges:
            plo, phi = self.ranges[name]
            lo, hi = np.minimum(lo, plo), np.maximum(hi, phi)
        self.ranges[name] = (lo, hi)

    def gat_layer(self, x, mask, name, prefix, concat_elu):
        w = self.w
        hh = x @ w[prefix + ".W"]
        self.note(f"{name}.hh", hh, mask)
        f = hh.shape[-1]
        a = w[prefix + ".a"][:, 0]
        src, dst = hh @ a[:f], hh @ a[f:]
        logit = src[:, :, None] + dst[:, None, :]
        logit = np.where(logit >= 0, logit, self.cfg.gat_alpha * logit)
        att = masked_softmax(logit, mask, self.cfg.softmax)
        pre = att @ hh
        self.note(f"{name}.pre", pre, mask)
        out = elu(pre) if concat_elu else np.tanh(pre)
        self.note(f"{name}.out", out, mask)
        return out

    def condition(self, obs, wind, mask):
        cfg, w = self.cfg, self.w
        b, a = mask.shape
        x, wl, p0, p10, frame = model_frame_inputs(cfg, obs, wind)
        self.note("input.traj", x, mask, per_channel_axis=1)
        self.note("input.wind", wl, mask, per_channel_axis=1)
        h = x.reshape(b * a, cfg.input_channels, OBS_LEN)
        m_flat = mask.reshape(-1)
        for i in range(len(cfg.tcn_channels)):
            p = f"tcn_encoder_x.network.{i}"
            h1 = np.maximum(causal_conv(h, w[p + ".conv1.weight"], w[p + ".conv1.bias"], 2**i), 0)
            self.note(f"tcn{i}.h1", h1, m_flat)
            r2 = np.maximum(causal_conv(h1, w[p + ".conv2.weight"], w[p + ".conv2.bias"], 2**i), 0)
            if p + ".downsample.weight" in w:
                res = causal_conv(h, w[p + ".downsample.weight"], w[p + ".downsample.bias"], 1)
            else:
                res = h
            u = r2 + res
            self.note(f"tcn{i}.u", u, m_flat)
            h = np.tanh(u)
            self.note(f"tcn{i}.out", h, m_flat)
        tcn = h.reshape(b, a, -1)
        cc = valid_conv(wl.reshape(b * a, 2, OBS_LEN), w["context_conv.weight"], w["context_conv.bias"])
        self.note("ctx.conv", cc, m_flat)
        ctx = np.maximum(cc[:, 0, :] @ w["context_linear.weight"].T + w["context_linear.bias"], 0).reshape(b, a, -1)
        self.note("ctx.out", ctx, mask)
        enc = np.concatenate([tcn, ctx], axis=-1)
        heads = [self.gat_layer(enc, mask, f"gat{h_}", f"gat.attention_{h_}", True) for h_ in range(cfg.gat_heads)]
        gat = self.gat_layer(np.concatenate(heads, -1), mask, "gatout", "gat.out_att", False)
        return np.concatenate([enc, gat], axis=-1), p0, p10, frame

    def decode(self, z, c, mask, p0, p10, frame):
        """z (K, Z) shared by all agents -> positions (K, B, A, 12, 3) and accelerations."""
        cfg, w = self.cfg, self.w
        k = z.shape[0]
        self.note("z", z)
        h = np.concatenate([np.broadcast_to(z[:, None, None, :], (k,) + c.shape[:2] + (z.shape[1],)), np.broadcast_to(c, (k,) + c.shape)], -1)
        n_layers = len(cfg.decoder_hidden) + 1
        km = np.broadcast_to(mask, (k,) + mask.shape)
        for i in range(n_layers):
            pre = h @ w[f"cvae.decoder.MLP.L{i}.weight"].T + w[f"cvae.decoder.MLP.L{i}.bias"]
            self.note(f"dec{i}.pre", pre, km)
            h = np.tanh(pre)
            self.note(f"dec{i}.out", h, km)
        hp = h.reshape(h.shape[:-1] + (3, cfg.mlp_p))
        acc = (hp @ w["linear_decoder.weight"].T + w["linear_decoder.bias"]).swapaxes(-1, -2)  # (K,B,A,12,3)
        local = verlet_np(acc, p0[None], p10[None])
        return frame_back(local, frame), acc

    def predict(self, obs, wind, mask, z):
        c, p0, p10, frame = self.condition(obs, wind, mask)
        return self.decode(z, c, mask, p0, p10, frame)[0]


# --- quantisation -------------------------------------------------------------------------


class QuantizedModel:
    """Tensors of docs/model-format.md section 5 (name -> (array, scale, zero point))."""

    def __init__(self, model: TrajAirNet, ranges: dict) -> None:
        self.cfg = cfg = model.cfg
        if cfg.mode_head:
            # the file format has no mode-probability head yet (docs/model-format.md)
            raise ValueError("export: configs with a mode head (mode_head = true) have no int8 format yet")
        w = float_weights(model)
        self.tensors: dict = {}
        q = {}  # activation name -> (s, zp)
        for name, (lo, hi) in ranges.items():
            if np.ndim(lo) == 0:
                q[name] = act_qparams(lo, hi)
        for name in ("input.traj", "input.wind"):
            lo, hi = ranges[name]
            pairs = [act_qparams(a, b) for a, b in zip(lo, hi)]
            q[name] = (np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]))
            self.put(f"{name}.scale", q[name][0].astype(np.float32))
            self.put(f"{name}.zero_point", q[name][1].astype(np.int32))
        if cfg.latent == "modes":
            zlo, zhi = float(w["modes"].min()), float(w["modes"].max())
        else:
            zlo, zhi = -4.0, 4.0  # N(0, I) draws and the Irwin-Hall generator (|z| <= 6) clip here
        q["z"] = act_qparams(zlo, zhi)
        self.q = q

        def seg_scales(segs):
            return np.concatenate([np.broadcast_to(np.asarray(s, dtype=np.float64), (n,)) for s, n in segs])

        def dense(name, weight, bias, in_scale, out):
            """weight (O, I[, k]) real, in_scale per input channel, out (s, zp) or scale."""
            shape = (1, -1) + (1,) * (weight.ndim - 2)
            wq, bq, sigma = quantize_weight(weight * in_scale.reshape(shape), bias)
            s_out, zp_out = out
            mult = np.array([quantize_multiplier(sg / s_out) for sg in sigma], dtype=np.int32).reshape(-1, 2)
            self.put(f"{name}.weight", wq)
            self.put(f"{name}.bias", bq)
            self.put(f"{name}.requant", mult, s_out, zp_out)
            return sigma

        chans = [cfg.input_channels] + list(cfg.tcn_channels)
        s_in = q["input.traj"][0]
        for i in range(len(cfg.tcn_channels)):
            p = f"tcn_encoder_x.network.{i}"
            c_in, c_out = chans[i], chans[i + 1]
            s_in_c = np.broadcast_to(np.asarray(s_in, dtype=np.float64), (c_in,))
            dense(f"{p}.conv1", w[p + ".conv1.weight"], w[p + ".conv1.bias"], s_in_c, q[f"tcn{i}.h1"])
            dense(f"{p}.conv2", w[p + ".conv2.weight"], w[p + ".conv2.bias"], np.full(c_out, q[f"tcn{i}.h1"][0]), q[f"tcn{i}.u"])
            if c_in != c_out:
                dense(f"{p}.downsample", w[p + ".downsample.weight"], w[p + ".downsample.bias"], s_in_c, q[f"tcn{i}.u"])
            else:
                mult = np.array([quantize_multiplier(sx / q[f"tcn{i}.u"][0]) for sx in s_in_c], dtype=np.int32)
                self.put(f"{p}.residual.requant", mult, *q[f"tcn{i}.u"])
            self.put(f"{p}.tanh_lut", make_lut(np.tanh, *q[f"tcn{i}.u"], *q[f"tcn{i}.out"]), *q[f"tcn{i}.out"])
            s_in = q[f"tcn{i}.out"][0]
        dense("context_conv", w["context_conv.weight"], w["context_conv.bias"], q["input.wind"][0], q["ctx.conv"])
        dense("context_linear", w["context_linear.weight"], w["context_linear.bias"], np.full(OBS_LEN - 1, q["ctx.conv"][0]), q["ctx.out"])
        last = len(cfg.tcn_channels) - 1
        n_tcn = cfg.tcn_channels[-1] * OBS_LEN
        enc_scales = seg_scales([(q[f"tcn{last}.out"][0], n_tcn), (q["ctx.out"][0], cfg.wind_out)])
        self.put("gat.leaky_relu", np.array(quantize_multiplier(cfg.gat_alpha), dtype=np.int32))

        def gat_layer(name, prefix, in_scales, lut_fn, lut_name):
            dense(f"{prefix}.W", w[prefix + ".W"].T, np.zeros(w[prefix + ".W"].shape[1]), in_scales, q[f"{name}.hh"])
            a = w[prefix + ".a"][:, 0]
            f = len(a) // 2
            s_a = max(np.abs(a).max() / 127.0, 1e-12)
            self.put(f"{prefix}.a", np.clip(np.round(a.reshape(2, f) / s_a), -127, 127).astype(np.int8), s_a, 0)
            s_hh = q[f"{name}.hh"][0]
            self.put(f"{prefix}.softmax", np.array(quantize_multiplier(s_hh * s_a * 2**26), dtype=np.int32))
            self.put(f"{prefix}.aggregate", np.array([quantize_multiplier(s_hh / 32768 / q[f"{name}.pre"][0])], dtype=np.int32), *q[f"{name}.pre"])
            self.put(lut_name, make_lut(lut_fn, *q[f"{name}.pre"], *q[f"{name}.out"]), *q[f"{name}.out"])

        for h in range(cfg.gat_heads):
            gat_layer(f"gat{h}", f"gat.attention_{h}", enc_scales, elu, f"gat.attention_{h}.elu_lut")
        head_scales = seg_scales([(q[f"gat{h}.out"][0], cfg.gat_hidden) for h in range(cfg.gat_heads)])
        gat_layer("gatout", "gat.out_att", head_scales, np.tanh, "gat.tanh_lut")

        s_z, zp_z = q["z"]
        self.put("latent.z", np.zeros(cfg.z_dim, dtype=np.int8), s_z, zp_z)
        if cfg.latent == "modes":
            self.put("latent.modes", quantize_input(w["modes"], s_z, zp_z).astype(np.int8), s_z, zp_z)
        dec_in = seg_scales([(s_z, cfg.z_dim), (q[f"tcn{last}.out"][0], n_tcn), (q["ctx.out"][0], cfg.wind_out), (q["gatout.out"][0], cfg.gat_in)])
        for i in range(len(cfg.decoder_hidden) + 1):
            p = f"cvae.decoder.MLP.L{i}"
            dense(p, w[p + ".weight"], w[p + ".bias"], dec_in, q[f"dec{i}.pre"])
            self.put(f"{p}.tanh_lut", make_lut(np.tanh, *q[f"dec{i}.pre"], *q[f"dec{i}.out"]), *q[f"dec{i}.out"])
            dec_in = np.full(w[p + ".weight"].shape[0], q[f"dec{i}.out"][0])
        # linear_decoder runs on each of the 3 axes of the last layer's (per-tensor) output.
        dense("linear_decoder", w["linear_decoder.weight"], w["linear_decoder.bias"], dec_in[: cfg.mlp_p], (MM, 0))

    def put(self, name, arr, scale=0.0, zp=0):
        self.tensors[name] = (np.ascontiguousarray(arr), float(scale), int(zp))

    def t(self, name):
        return self.tensors[name][0]

    def sz(self, name):
        return self.tensors[name][1], self.tensors[name][2]


# --- integer simulation (sections 4.3-4.8) --------------------------------------------------


class IntegerGraph:
    def __init__(self, qm: QuantizedModel) -> None:
        self.qm, self.cfg = qm, qm.cfg

    def _dense(self, name, x_centered):
        """x_centered (..., I) float64 of integers (q - zp) -> int32 accumulators (..., O)."""
        w = self.qm.t(f"{name}.weight").astype(np.float64)
        acc = x_centered @ w.T + self.qm.t(f"{name}.bias")
        return np.rint(acc).astype(np.int64)

    def _req(self, name, acc, relu=False, axis=-1):
        mult = self.qm.t(f"{name}.requant")
        s, zp = self.qm.sz(f"{name}.requant")
        shape = [1] * acc.ndim
        shape[axis] = -1
        r = requant(acc, mult[:, 0].reshape(shape), mult[:, 1].reshape(shape))
        lo = max(-128, zp) if relu else -128
        return np.clip(zp + r, lo, 127)

    def _conv(self, name, xc, dilation, causal=True):
        w = self.qm.t(f"{name}.weight").astype(np.float64)
        b = self.qm.t(f"{name}.bias").astype(np.float64)
        acc = causal_conv(xc, w, b, dilation) if causal else valid_conv(xc, w, b)
        return np.rint(acc).astype(np.int64)

    @staticmethod
    def _lut(lut, codes):
        return lut[(codes.astype(np.int64) & 0xFF)].astype(np.int64)

    def _gat(self, prefix, x_centered, mask, lut_name):
        qm, cfg = self.qm, self.cfg
        hh = self._req(f"{prefix}.W", self._dense(f"{prefix}.W", x_centered))  # (B, A, F)
        s_hh, zp_hh = qm.sz(f"{prefix}.W.requant")
        a = qm.t(f"{prefix}.a").astype(np.float64)
        s_a = qm.sz(f"{prefix}.a")[0]
        hc = (hh - zp_hh).astype(np.float64)
        src = np.rint(hc @ a[0]).astype(np.int64)
        dst = np.rint(hc @ a[1]).astype(np.int64)
        logit = src[:, :, None] + dst[:, None, :]
        lk = qm.t("gat.leaky_relu")
        logit = np.where(logit >= 0, logit, requant(logit, lk[0], lk[1]))
        att = masked_softmax(logit * (s_hh * s_a), mask, cfg.softmax)
        p = np.rint(att * 32768.0)
        agg = np.rint(p @ hc).astype(np.int64)
        ag = qm.t(f"{prefix}.aggregate")[0]
        s_pre, zp_pre = qm.sz(f"{prefix}.aggregate")
        pre = np.clip(zp_pre + requant(agg, ag[0], ag[1]), -128, 127)
        return self._lut(qm.t(lut_name), pre)

    def condition(self, obs, wind, mask):
        qm, cfg = self.qm, self.cfg
        b, a = mask.shape
        x, wl, p0, p10, frame = model_frame_inputs(cfg, obs, wind)
        ts, tz = qm.t("input.traj.scale").astype(np.float64), qm.t("input.traj.zero_point")
        ws, wz = qm.t("input.wind.scale").astype(np.float64), qm.t("input.wind.zero_point")
        xq = quantize_input(x, ts[:, None], tz[:, None])
        wq = quantize_input(wl, ws[:, None], wz[:, None])
        hc = (xq - tz[:, None]).reshape(b * a, cfg.input_channels, OBS_LEN).astype(np.float64)
        chans = [cfg.input_channels] + list(cfg.tcn_channels)
        for i in range(len(cfg.tcn_channels)):
            p = f"tcn_encoder_x.network.{i}"
            h1 = self._req(f"{p}.conv1", self._conv(f"{p}.conv1", hc, 2**i), relu=True, axis=1)
            zp_h1 = qm.sz(f"{p}.conv1.requant")[1]
            r2 = np.maximum(self._conv(f"{p}.conv2", (h1 - zp_h1).astype(np.float64), 2**i), 0)
            m2 = qm.t(f"{p}.conv2.requant")
            s_u, zp_u = qm.sz(f"{p}.conv2.requant")
            part2 = requant(r2, m2[:, 0][None, :, None], m2[:, 1][None, :, None])
            if chans[i] != chans[i + 1]:
                res = self._conv(f"{p}.downsample", hc, 1)
                mr = qm.t(f"{p}.downsample.requant")
            else:
                res = np.rint(hc).astype(np.int64)
                mr = qm.t(f"{p}.residual.requant")
            part_r = requant(res, mr[:, 0][None, :, None], mr[:, 1][None, :, None])
            u = np.clip(zp_u + part2 + part_r, -128, 127)
            y = self._lut(qm.t(f"{p}.tanh_lut"), u)
            hc = (y - qm.sz(f"{p}.tanh_lut")[1]).astype(np.float64)
        tcn_c = hc.reshape(b, a, -1)
        wc = (wq - wz[:, None]).reshape(b * a, 2, OBS_LEN).astype(np.float64)
        cc = self._req("context_conv", self._conv("context_conv", wc, 1, causal=False), axis=1)
        ccz = qm.sz("context_conv.requant")[1]
        ctx = self._req("context_linear", self._dense("context_linear", (cc[:, 0, :] - ccz).astype(np.float64)), relu=True)
        ctx_c = (ctx - qm.sz("context_linear.requant")[1]).reshape(b, a, -1).astype(np.float64)
        enc_c = np.concatenate([tcn_c, ctx_c], -1)
        heads = []
        for h in range(cfg.gat_heads):
            out = self._gat(f"gat.attention_{h}", enc_c, mask, f"gat.attention_{h}.elu_lut")
            heads.append((out - qm.sz(f"gat.attention_{h}.elu_lut")[1]).astype(np.float64))
        gat = self._gat("gat.out_att", np.concatenate(heads, -1), mask, "gat.tanh_lut")
        gat_c = (gat - qm.sz("gat.tanh_lut")[1]).astype(np.float64)
        return np.concatenate([enc_c, gat_c], -1), p0, p10, frame

    def decode(self, zq, c, p0, p10, frame):
        """zq (K, Z) int8 codes -> positions (K, B, A, 12, 3) km."""
        qm, cfg = self.qm, self.cfg
        k = zq.shape[0]
        zc = (zq - qm.sz("latent.z")[1]).astype(np.float64)
        h = np.concatenate([np.broadcast_to(zc[:, None, None, :], (k,) + c.shape[:2] + (cfg.z_dim,)), np.broadcast_to(c, (k,) + c.shape)], -1)
        for i in range(len(cfg.decoder_hidden) + 1):
            p = f"cvae.decoder.MLP.L{i}"
            pre = self._req(p, self._dense(p, h))
            y = self._lut(qm.t(f"{p}.tanh_lut"), pre)
            h = (y - qm.sz(f"{p}.tanh_lut")[1]).astype(np.float64)
        hp = h.reshape(h.shape[:-1] + (3, cfg.mlp_p))
        acc = self._dense("linear_decoder", hp)  # (K, B, A, 3, 12)
        ml = qm.t("linear_decoder.requant")
        acc_mm = requant(acc, ml[:, 0], ml[:, 1]).swapaxes(-1, -2)  # (K, B, A, 12, 3)
        P0 = round_half_away(p0 / MM).astype(np.int64)
        P10 = round_half_away(p10 / MM).astype(np.int64)
        pos = verlet_np(acc_mm, P0[None], P10[None])
        pos = np.clip(pos, -(2**31), 2**31 - 1)
        return frame_back(pos * MM, frame)

    def z_codes(self, z_float):
        s, zp = self.qm.sz("latent.z")
        return quantize_input(z_float, s, zp)

    def predict(self, obs, wind, mask, zq):
        c, p0, p10, frame = self.condition(obs, wind, mask)
        return self.decode(zq, c, p0, p10, frame)


# --- file writing / reading ----------------------------------------------------------------


def flags_of(cfg) -> int:
    return (
        (0 if cfg.softmax == "dim0" else 1)
        | ((0 if cfg.latent == "cvae" else 1) << 2)
        | ((0 if cfg.frame == "absolute" else 1) << 4)
    )


def header_fields(cfg) -> dict:
    dec_sizes = list(cfg.decoder_hidden) + [3 * cfg.mlp_p]
    if len(cfg.tcn_channels) > 8 or len(dec_sizes) > 8:
        raise ValueError("at most 8 TCN blocks and 8 decoder layers")
    return dict(
        flags=flags_of(cfg),
        dims=[OBS_LEN, N_PRED, cfg.input_channels, cfg.tcn_kernel, len(cfg.tcn_channels), 0],
        channels=list(cfg.tcn_channels) + [0] * (8 - len(cfg.tcn_channels)),
        mid=[2, 2, cfg.wind_out, cfg.gat_heads, cfg.gat_hidden, cfg.gat_in, cfg.z_dim,
             cfg.n_modes if cfg.latent == "modes" else 0, len(dec_sizes), 0],
        dec=dec_sizes + [0] * (8 - len(dec_sizes)),
        tail=[cfg.mlp_p, 0],
        slope=cfg.gat_alpha,
    )


def is_tcn_conv_weight(name: str) -> bool:
    """The tensors whose layout differs between format v1 and v2 (section 9): the TCN's
    `conv1` / `conv2` weights (`downsample` has k = 1, no padding taps, and keeps v1's)."""
    return name.startswith("tcn_encoder_x.network.") and name.endswith((".conv1.weight", ".conv2.weight"))


def to_file_layout(name: str, arr: np.ndarray, version: int) -> np.ndarray:
    """A tensor in PyTorch's layout (as `QuantizedModel` and `IntegerGraph` hold it) in the
    file layout of `version`: v2 stores the TCN conv weights `[C_out, k, C_in]`."""
    if version == 2 and is_tcn_conv_weight(name):
        return np.ascontiguousarray(arr.transpose(0, 2, 1))
    return arr


def from_file_layout(name: str, arr: np.ndarray, version: int) -> np.ndarray:
    """The inverse of `to_file_layout` (the file's v2 `[C_out, k, C_in]` back to `[C_out, C_in, k]`)."""
    if version == 2 and is_tcn_conv_weight(name):
        if arr.ndim != 3:
            raise ModelFileError(f"tensor {name}: rank {arr.ndim}, a conv weight has 3")
        return np.ascontiguousarray(arr.transpose(0, 2, 1))
    return arr


def write_model_file(qm: QuantizedModel, path: str, version: int = VERSION) -> bytes:
    """The `.tjq8` bytes of `qm` in format `version` (2, or 1 for tests and old readers:
    the same tensors, the TCN conv weights in PyTorch's layout), written to `path` if given."""
    if version not in VERSIONS:
        raise ValueError(f"format version {version} not in {VERSIONS}")
    names = list(qm.tensors)
    n = len(names)
    payload_offset = 128 + 100 * n
    entries, chunks, offset = [], [], payload_offset
    for name in names:
        arr, scale, zp = qm.tensors[name]
        arr = to_file_layout(name, arr, version)
        dt = DTYPES[arr.dtype]
        if len(name.encode()) > 63 or not 1 <= arr.ndim <= 4:
            raise ValueError(f"tensor {name}: name too long or bad rank")
        data = arr.astype(arr.dtype.newbyteorder("<")).tobytes()
        shape = list(arr.shape) + [0] * (4 - arr.ndim)
        entries.append(struct.pack(ENTRY_FMT, name.encode(), dt, arr.ndim, 0, *shape, offset, len(data), scale, zp))
        pad = (-len(data)) % 4
        chunks.append(data + b"\0" * pad)
        offset += len(data) + pad
    file_size = offset + 4
    h = header_fields(qm.cfg)
    header = struct.pack(
        HEADER_FMT, MAGIC, version, 128, file_size, n, 128, payload_offset, h["flags"],
        *h["dims"], *h["channels"], *h["mid"], *h["dec"], *h["tail"], h["slope"],
    )
    body = header + b"".join(entries) + b"".join(chunks)
    assert len(body) == file_size - 4
    blob = body + struct.pack("<I", zlib.crc32(body) & 0xFFFFFFFF)
    if path:
        with open(path, "wb") as f:
            f.write(blob)
    return blob


def read_model_file(blob: bytes):
    """Parse and validate a `.tjq8` file -> (header dict, {name: (array, scale, zp)}), the
    arrays in the file's layout (header["version"] says which; `LoadedModel` converts)."""
    if len(blob) < 132:
        raise ModelFileError("too short")
    fields = struct.unpack(HEADER_FMT, blob[:128])
    magic, version, hsize, fsize, n, toff, poff, flags = fields[:8]
    if magic != MAGIC:
        raise ModelFileError("bad magic")
    if version not in VERSIONS:
        raise ModelFileError(f"unsupported version {version}")
    if hsize != 128 or toff != 128 or poff != 128 + 100 * n:
        raise ModelFileError("bad header")
    if fsize != len(blob) or fsize % 4:
        raise ModelFileError("size mismatch")
    stored = struct.unpack("<I", blob[-4:])[0]
    computed = zlib.crc32(blob[:-4]) & 0xFFFFFFFF
    if stored != computed:
        raise ModelFileError(f"bad checksum: stored {stored:#x}, computed {computed:#x}")
    rest = fields[8:]
    header = dict(
        version=version, flags=flags, dims=list(rest[0:6]), channels=list(rest[6:14]), mid=list(rest[14:24]),
        dec=list(rest[24:32]), tail=list(rest[32:34]), slope=rest[34],
    )
    tensors = {}
    for i in range(n):
        e = struct.unpack(ENTRY_FMT, blob[128 + 100 * i : 228 + 100 * i])
        raw_name, dt, rank, _, s0, s1, s2, s3, off, length, scale, zp = e
        name = raw_name.rstrip(b"\0").decode("ascii")
        if dt not in DTYPE_CODES or not 1 <= rank <= 4 or off % 4 or off < poff or off + length > fsize - 4:
            raise ModelFileError(f"bad tensor entry {i}")
        shape = (s0, s1, s2, s3)[:rank]
        dtype = DTYPE_CODES[dt].newbyteorder("<")
        if length != int(np.prod(shape)) * dtype.itemsize:
            raise ModelFileError(f"bad tensor entry {i}: length")
        if name in tensors:
            raise ModelFileError(f"duplicate tensor {name}")
        tensors[name] = (np.frombuffer(blob, dtype=dtype, count=int(np.prod(shape)), offset=off).reshape(shape), scale, zp)
    return header, tensors


# --- golden vectors -------------------------------------------------------------------------


def golden_scenes(windows, n_windows, rng):
    """A few real windows: at least one each with 1, 3 and 5 agents where the data has them."""
    by_count = {}
    for w in range(len(windows)):
        by_count.setdefault(int(windows.n_agents[w]), []).append(w)
    chosen = []
    for count in (1, 3, 5, 2, 4):
        if count in by_count:
            chosen.append(by_count[count][rng.integers(len(by_count[count]))])
    while len(chosen) < n_windows:
        chosen.append(int(rng.integers(len(windows))))
    return chosen[:n_windows]


def calibration_ranges(model, windows, n_windows, seed, k=5):
    fg = FloatGraph(model)
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(windows), size=min(n_windows, len(windows)), replace=False)
    from .metrics import pad_windows

    for lo in range(0, len(idx), 256):
        part = idx[lo : lo + 256]
        obs, _, wind, mask = pad_windows(windows, part, int(windows.n_agents[part].max()))
        c, p0, p10, frame = fg.condition(obs, wind, mask)
        z = fg.w["modes"][:k] if model.cfg.latent == "modes" else rng.standard_normal((k, model.cfg.z_dim))
        fg.decode(z, c, mask, p0, p10, frame)
    return fg.ranges


def saturating_inputs(cfg) -> list:
    """The activations only a tanh reads (its lookup table is their only consumer): the TCN
    blocks' sums, the decoder layers' pre-activations and the output attention's."""
    names = [f"tcn{i}.u" for i in range(len(cfg.tcn_channels))]
    names += [f"dec{i}.pre" for i in range(len(cfg.decoder_hidden) + 1)]
    return names + ["gatout.pre"]


def clip_saturating_ranges(ranges: dict, cfg, t: float) -> dict:
    """Calibrated ranges with those of `saturating_inputs` cut to [-t, t].

    A tanh is flat past |x| = 3 (1 - tanh(3.5) = 0.0018, a quarter of the output's int8
    step over [-1, 1]), so codes spent on |x| > t buy nothing, while min/max calibration
    spreads the 256 codes over outliers (the TCN sums reach 22): the step near 0, where
    tanh is steepest, is then 0.09 instead of 0.02. The integer graph clamps the sum to
    int8 before the table (section 4.4), so a value past t reads tanh(+-t)."""
    out = dict(ranges)
    for name in saturating_inputs(cfg):
        lo, hi = out[name]
        out[name] = (max(float(lo), -t), min(float(hi), t))
    return out


def run_export(args) -> None:
    from .data import load_windows
    from .checkpoint import load_model
    from .metrics import pad_windows

    torch.set_num_threads(1)
    model = load_model(args.model).double()
    windows = load_windows(args.calib, stride=10)
    ranges = calibration_ranges(model, windows, args.calib_windows, args.seed)
    if args.tanh_range is not None:
        ranges = clip_saturating_ranges(ranges, model.cfg, args.tanh_range)
    qm = QuantizedModel(model, ranges)
    blob = write_model_file(qm, args.out, getattr(args, "format_version", VERSION))
    read_model_file(blob)  # round trip
    n_weights = sum(t[0].size for name, t in qm.tensors.items() if name.endswith(".weight"))
    print(f"wrote {args.out}: {len(blob)} bytes, {len(qm.tensors)} tensors, {n_weights} int8 weights")
    if args.golden:
        rng = np.random.default_rng(args.seed)
        chosen = golden_scenes(windows, args.golden_windows, rng)
        ig = IntegerGraph(qm)
        scenes = []
        for w in chosen:
            obs, _, wind, mask = pad_windows(windows, [w], int(windows.n_agents[w]))
            scenes.append(golden_scene(model, ig, obs, wind, mask, rng))
        write_golden(args.golden, os.path.basename(args.out), scenes)
        print(f"wrote {args.golden}: {len(scenes)} scenes")


def golden_scene(model, ig, obs, wind, mask, rng, n_samples=3):
    cfg = model.cfg
    a = int(mask.sum())
    t = lambda v: torch.from_numpy(v).double()  # noqa: E731
    if cfg.latent == "modes":
        picks = list(range(min(cfg.n_modes, n_samples)))
        zf = model.modes.detach().double().numpy()[picks]
        zq = ig.qm.t("latent.modes")[picks].astype(np.int64)
    else:
        picks = [None] * n_samples
        zf = rng.standard_normal((n_samples, cfg.z_dim))
        zq = ig.z_codes(zf)
    with torch.no_grad():
        c, frame = model.encode(t(obs), t(wind), torch.from_numpy(mask))
        fp = model.decode(t(zf)[:, None, None, :], c, t(obs), frame).numpy()
    ip = ig.predict(obs, wind, mask, zq)
    samples = []
    for j, pick in enumerate(picks):
        samples.append({
            "z": None if cfg.latent == "modes" else zf[j].tolist(),
            "mode": pick,
            "float_pred": fp[j, 0, :a].tolist(),
            "int8_pred": ip[j, 0, :a].tolist(),
        })
    return {
        "obs": obs[0, :a].tolist(),
        "wind": wind[0, :a].tolist(),
        "float_gat_in": c[0, :a, : cfg.gat_in].numpy().tolist(),
        "float_gat_out": c[0, :a, cfg.gat_in :].numpy().tolist(),
        "samples": samples,
    }


def write_golden(path, model_name, scenes):
    with open(path, "w") as f:
        json.dump({"format": "trajair-golden", "version": 1, "model": model_name, "scenes": scenes}, f)
        f.write("\n")


class LoadedModel:
    """A `.tjq8` file read back, with the configuration rebuilt from its header, so that
    `IntegerGraph` runs exactly what was written. The tensors are held in PyTorch's layout
    whatever the file's version (v2's tap-major TCN weights transposed back), so one
    simulation serves both: the skipped padding taps are exact zeros of its sums too."""

    def __init__(self, blob: bytes) -> None:
        from .model import ModelConfig

        header, tensors = read_model_file(blob)
        flags = header["flags"]
        if flags & ~0x3F or (flags & 3) > 1 or ((flags >> 2) & 3) > 1 or ((flags >> 4) & 3) > 1:
            raise ModelFileError(f"unknown flag bits {flags:#x}")
        obs_len, pred_len, c0, k, n_blocks, _ = header["dims"]
        _, _, wind_out, heads, hidden, g, z_dim, n_modes, n_dec, _ = header["mid"]
        if obs_len != OBS_LEN or pred_len != N_PRED or not 1 <= n_blocks <= 8 or not 1 <= n_dec <= 8:
            raise ModelFileError("bad config")
        dec = header["dec"][:n_dec]
        mlp_p = header["tail"][0]
        self.cfg = ModelConfig(
            tcn_channels=header["channels"][:n_blocks], tcn_kernel=k, wind_out=wind_out, gat_heads=heads,
            gat_hidden=hidden, gat_alpha=header["slope"], softmax="row" if flags & 3 else "dim0",
            latent="modes" if (flags >> 2) & 3 else "cvae", z_dim=z_dim, n_modes=max(n_modes, 1),
            decoder_hidden=dec[:-1], mlp_p=mlp_p, frame="agent" if (flags >> 4) & 3 else "absolute",
        )
        if self.cfg.input_channels != c0 or self.cfg.gat_in != g or dec[-1] != 3 * mlp_p:
            raise ModelFileError("inconsistent config")
        self.version = header["version"]
        self.tensors = {name: (from_file_layout(name, arr, self.version), s, zp) for name, (arr, s, zp) in tensors.items()}
        k = self.cfg.tcn_kernel
        for name, (arr, _, _) in self.tensors.items():
            if is_tcn_conv_weight(name) and (arr.ndim != 3 or arr.shape[2] != k):
                raise ModelFileError(f"tensor {name}: shape {arr.shape} is not [C_out, C_in, {k}] in version {self.version}")

    def t(self, name):
        return self.tensors[name][0]

    def sz(self, name):
        return self.tensors[name][1], self.tensors[name][2]


def int8_samples(qm, obs, wind, mask, k: int, seed: int = 0):
    """Best-of-k sample set of the integer graph: modes 0..k-1, or k seeded N(0, I) draws."""
    ig = IntegerGraph(qm)
    if qm.cfg.latent == "modes":
        zq = qm.t("latent.modes")[:k].astype(np.int64)
    else:
        zq = ig.z_codes(np.random.default_rng(seed).standard_normal((k, qm.cfg.z_dim)))
    return ig.predict(obs, wind, mask, zq)
