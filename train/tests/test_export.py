"""Export round trip (docs/model-format.md): write, re-read, check header / CRC / tensors,
and the integer simulation against the float model."""

import json
import os
import struct
import zlib

import numpy as np
import pytest
import torch

from conftest import SAMPLE
from trajair_train.data import load_windows
from trajair_train.export import (
    FloatGraph, IntegerGraph, LoadedModel, ModelFileError, QuantizedModel, calibration_ranges,
    clip_saturating_ranges, int8_samples, is_tcn_conv_weight, quantize_multiplier, read_model_file,
    requant, saturating_inputs, write_model_file,
)
from trajair_train.metrics import MetricAccumulator, pad_windows
from trajair_train.model import CONFIGS, build

REPO = os.path.normpath(os.path.join(os.path.dirname(__file__), "..", ".."))


@pytest.fixture(scope="module")
def sample_windows():
    return load_windows(SAMPLE)


def _export(name, windows):
    model = build(CONFIGS[name], seed=3).double().eval()
    qm = QuantizedModel(model, calibration_ranges(model, windows, 200, seed=0))
    return model, qm, write_model_file(qm, None)


def test_quantize_multiplier_and_rounding():
    m, s = quantize_multiplier(0.2)
    assert 2**30 <= m < 2**31 and m * 2.0 ** (s - 31) == pytest.approx(0.2, rel=1e-9)
    assert quantize_multiplier(0.0) == (0, 0)
    m, s = quantize_multiplier(1.0)
    # R(x, M, shift) with real multiplier 1.0 is the identity; 0.5 rounds half up.
    assert list(requant(np.array([5, -5, 1 << 20]), m, s)) == [5, -5, 1 << 20]
    m, s = quantize_multiplier(0.5)
    assert list(requant(np.array([3, -3, 1]), m, s)) == [2, -1, 1]


@pytest.mark.parametrize("name", ["tiny", "tiny_cvae"])
def test_round_trip(name, sample_windows):
    model, qm, blob = _export(name, sample_windows)
    assert len(blob) % 4 == 0
    assert blob[:8] == b"TRJAIRQ8"
    version, hsize, fsize, n = struct.unpack("<HHII", blob[8:20])
    assert (version, hsize, fsize, n) == (2, 128, len(blob), len(qm.tensors))
    assert struct.unpack("<I", blob[-4:])[0] == zlib.crc32(blob[:-4]) & 0xFFFFFFFF
    header, tensors = read_model_file(blob)
    cfg = model.cfg
    assert header["channels"][: len(cfg.tcn_channels)] == cfg.tcn_channels
    assert header["mid"][5] == cfg.gat_in == cfg.tcn_channels[-1] * 11 + cfg.wind_out
    assert set(tensors) == set(qm.tensors)
    assert header["version"] == 2
    for key, (arr, scale, zp) in qm.tensors.items():
        got, gscale, gzp = tensors[key]
        if is_tcn_conv_weight(key):  # v2: [C_out, k, C_in] in the file
            assert got.shape == (arr.shape[0], arr.shape[2], arr.shape[1])
            got = got.transpose(0, 2, 1)
        np.testing.assert_array_equal(got, arr)
        assert got.dtype == arr.dtype and gzp == zp and gscale == pytest.approx(scale, rel=1e-6)
    w = tensors["tcn_encoder_x.network.0.conv1.weight"][0]
    assert w.dtype == np.int8 and w.min() >= -127 and np.abs(w.astype(int)).max() == 127
    # Rebuilt configuration equals the model's.
    loaded = LoadedModel(blob)
    for field in ("tcn_channels", "gat_heads", "gat_hidden", "softmax", "latent", "frame", "z_dim", "mlp_p"):
        assert getattr(loaded.cfg, field) == getattr(cfg, field)


@pytest.mark.parametrize("name", ["tiny", "tiny_cvae"])
def test_v1_and_v2_files_hold_the_same_model(name, sample_windows):
    """Format v2 differs from v1 only in the TCN conv weights' layout (docs/model-format.md
    section 9): the same bytes elsewhere, those tensors transposed, and the integer
    simulation of either file (or of the model in memory) gives the same predictions exactly."""
    model, qm, v2 = _export(name, sample_windows)
    v1 = write_model_file(qm, None, version=1)
    assert len(v1) == len(v2) and struct.unpack("<H", v1[8:10])[0] == 1 and struct.unpack("<H", v2[8:10])[0] == 2
    h1, t1 = read_model_file(v1)
    h2, t2 = read_model_file(v2)
    assert (h1.pop("version"), h2.pop("version")) == (1, 2) and h1 == h2
    moved = [k for k in t1 if is_tcn_conv_weight(k)]
    assert len(moved) == 2 * len(model.cfg.tcn_channels)
    for key in t1:
        a, b = t1[key][0], t2[key][0]
        if key in moved:
            assert b.shape == (a.shape[0], a.shape[2], a.shape[1])
            np.testing.assert_array_equal(b, a.transpose(0, 2, 1))
            assert not np.array_equal(b.ravel(), a.ravel())  # really re-laid out
        else:
            np.testing.assert_array_equal(a, b)
    # everything outside those tensors' data, the version field and the CRC is identical
    diff = np.flatnonzero(np.frombuffer(v1, np.uint8) != np.frombuffer(v2, np.uint8))
    spans = [(8, 10), (len(v1) - 4, len(v1))]
    for i in range(len(t1)):
        e = struct.unpack("<64sBBH4IIIfi", v1[128 + 100 * i : 228 + 100 * i])
        if is_tcn_conv_weight(e[0].rstrip(b"\0").decode()):
            spans += [(128 + 100 * i + 68, 128 + 100 * i + 84), (e[8], e[8] + e[9])]
    assert all(any(lo <= d < hi for lo, hi in spans) for d in diff)
    w = sample_windows
    obs, _, wind, mask = pad_windows(w, np.arange(0, len(w), 11), int(w.n_agents.max()))
    l1, l2 = LoadedModel(v1), LoadedModel(v2)
    assert (l1.version, l2.version) == (1, 2)
    zq = IntegerGraph(qm).z_codes(np.random.default_rng(4).standard_normal((3, model.cfg.z_dim)))
    if model.cfg.latent == "modes":
        zq = qm.t("latent.modes")[:3].astype(np.int64)
    want = IntegerGraph(qm).predict(obs, wind, mask, zq)
    np.testing.assert_array_equal(IntegerGraph(l1).predict(obs, wind, mask, zq), want)
    np.testing.assert_array_equal(IntegerGraph(l2).predict(obs, wind, mask, zq), want)
    # a v2 file labelled v1 (its weights in the other layout) is refused, not misread
    bad = bytearray(v2)
    bad[8:10] = struct.pack("<H", 1)
    bad[-4:] = struct.pack("<I", zlib.crc32(bytes(bad[:-4])) & 0xFFFFFFFF)
    with pytest.raises(ModelFileError, match="shape"):
        LoadedModel(bytes(bad))
    bad[8:10] = struct.pack("<H", 3)
    bad[-4:] = struct.pack("<I", zlib.crc32(bytes(bad[:-4])) & 0xFFFFFFFF)
    with pytest.raises(ModelFileError, match="version"):
        read_model_file(bytes(bad))


def test_corruption_is_rejected(sample_windows):
    _, _, blob = _export("tiny", sample_windows)
    bad = bytearray(blob)
    bad[200] ^= 0x40
    with pytest.raises(ModelFileError, match="checksum"):
        read_model_file(bytes(bad))
    with pytest.raises(ModelFileError, match="magic"):
        read_model_file(b"XRJAIRQ8" + blob[8:])
    with pytest.raises(ModelFileError):
        read_model_file(blob[:-8])
    rng = np.random.default_rng(0)
    for _ in range(3000):
        m = bytearray(blob)
        m[rng.integers(len(m) - 4)] = rng.integers(256)
        body = bytes(m[:-4])
        m[-4:] = struct.pack("<I", zlib.crc32(body) & 0xFFFFFFFF)  # valid CRC: the parser must check fields
        try:
            LoadedModel(bytes(m))
        except (ModelFileError, ValueError):
            pass


@pytest.mark.parametrize("name", ["tiny", "tiny_cvae"])
def test_float_graph_is_the_torch_model_and_int8_is_close(name, sample_windows):
    model, qm, blob = _export(name, sample_windows)
    w = sample_windows
    obs, pred, wind, mask = pad_windows(w, np.arange(0, len(w), 7), int(w.n_agents.max()))
    z = torch.randn(3, model.cfg.z_dim, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    if model.cfg.latent == "modes":
        z = model.modes.detach()[:3]
    with torch.no_grad():
        ref = model.predict(torch.from_numpy(obs), torch.from_numpy(wind), torch.from_numpy(mask), z).numpy()
    fg = FloatGraph(model).predict(obs, wind, mask, z.numpy())
    assert np.abs(fg - ref)[:, mask].max() < 1e-9
    # Integer simulation from the file as written: close to float on the ADE.
    loaded = LoadedModel(blob)
    ig = IntegerGraph(loaded)
    zq = ig.z_codes(z.numpy()) if model.cfg.latent == "cvae" else loaded.t("latent.modes")[:3].astype(np.int64)
    q = ig.predict(obs, wind, mask, zq)
    err = np.sqrt(((q - ref) ** 2).sum(-1))[:, mask]
    truth_err = np.sqrt(((ref - pred[None]) ** 2).sum(-1))[:, mask]
    assert err.mean() < 0.05 * truth_err.mean()
    a, b = MetricAccumulator(), MetricAccumulator()
    a.add_batch(ref, pred, mask)
    b.add_batch(int8_samples(loaded, obs, wind, mask, 3, 0) if model.cfg.latent == "modes" else q, pred, mask)
    assert abs(b.scores().paper_ade - a.scores().paper_ade) < 0.03 * a.scores().paper_ade


@pytest.mark.parametrize("name", ["tiny", "tiny_cvae"])
def test_committed_test_models_parse_and_match_their_golden_vectors(name):
    path = os.path.join(REPO, "models", "test", f"{name}.tjq8")
    loaded = LoadedModel(open(path, "rb").read())
    golden = json.load(open(os.path.join(REPO, "models", "test", f"{name}.golden.json")))
    assert golden["format"] == "trajair-golden" and golden["model"] == f"{name}.tjq8"
    counts = [len(s["obs"]) for s in golden["scenes"]]
    assert {1, 3, 5} <= set(counts)
    ig = IntegerGraph(loaded)
    for scene in golden["scenes"]:
        obs = np.array(scene["obs"])[None]
        wind = np.array(scene["wind"])[None]
        mask = np.ones((1, obs.shape[1]), dtype=bool)
        for s in scene["samples"]:
            if s["mode"] is not None:
                zq = loaded.t("latent.modes")[[s["mode"]]].astype(np.int64)
            else:
                zq = ig.z_codes(np.array(s["z"])[None])
            got = ig.predict(obs, wind, mask, zq)[0, 0]
            np.testing.assert_allclose(got, np.array(s["int8_pred"]), atol=1e-9)
            assert np.abs(got - np.array(s["float_pred"])).max() < 0.25


def test_tanh_inputs_cut_to_the_range_where_tanh_is_not_flat(sample_windows):
    """--tanh-range: only the tanh inputs' ranges are cut, the tables saturate at tanh(+-t),
    and with outliers in the calibration (a range of +-30) the integer graph is nearer the
    float graph cut than uncut."""
    model = build(CONFIGS["tiny"], seed=3).double().eval()
    w = sample_windows
    ranges = calibration_ranges(model, w, 200, seed=0)
    names = saturating_inputs(model.cfg)
    assert set(names) <= set(ranges) and len(names) == len(model.cfg.tcn_channels) + len(model.cfg.decoder_hidden) + 2
    wide = {k: ((-30.0, 30.0) if k in names else v) for k, v in ranges.items()}
    cut = clip_saturating_ranges(wide, model.cfg, 3.5)
    for k, v in cut.items():
        if k in names:
            assert v == (-3.5, 3.5)
        else:
            assert v is wide[k]
    qm = QuantizedModel(model, cut)
    s_out, zp_out = qm.sz("tcn_encoder_x.network.0.tanh_lut")
    assert qm.t("tcn_encoder_x.network.0.tanh_lut")[127] == np.clip(np.round(np.tanh(3.5) / s_out) + zp_out, -128, 127)
    obs, _, wind, mask = pad_windows(w, np.arange(0, len(w), 7), int(w.n_agents.max()))
    z = model.modes.detach().numpy()[:3]
    ref = FloatGraph(model).predict(obs, wind, mask, z)
    errs = []
    for r in (wide, cut):
        loaded = LoadedModel(write_model_file(QuantizedModel(model, r), None))
        q = IntegerGraph(loaded).predict(obs, wind, mask, loaded.t("latent.modes")[:3].astype(np.int64))
        errs.append(np.sqrt(((q - ref) ** 2).sum(-1))[:, mask].mean())
    assert errs[1] < 0.5 * errs[0], errs
