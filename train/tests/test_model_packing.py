"""The per-agent parts run on the real agents only (`TrajAirNet.pack_agents`): the real
agents' futures equal the padded computation's, and do not depend on what the padding
holds."""

import pytest
import torch

from trajair_train.model import CONFIGS, build, real_slots


def scene(seed, b=6, a=5):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(b, a, 11, 3, generator=g).cumsum(2) * 0.2
    wind = torch.randn(b, a, 11, 2, generator=g)
    counts = torch.tensor([1, 2, 5, 3, 1, 4])[:b]
    mask = torch.arange(a)[None, :] < counts[:, None]
    # as pad_windows pads: the first agent repeated
    first = lambda t: t[:, :1].expand_as(t)  # noqa: E731
    m4 = mask[:, :, None, None]
    return torch.where(m4, obs, first(obs)), torch.where(m4, wind, first(wind)), mask


def test_real_slots_index_the_real_agents_and_send_padding_to_the_first():
    mask = torch.tensor([[1, 1, 0], [1, 0, 0], [1, 1, 1]], dtype=torch.bool)
    idx, src = real_slots(mask)
    assert idx.tolist() == [0, 1, 3, 6, 7, 8]
    # slots: w0 a0 a1 pad | w1 a0 pad pad | w2 a0 a1 a2 -> packed rows
    assert src.tolist() == [0, 1, 0, 2, 2, 2, 3, 4, 5]


@pytest.mark.parametrize("name", ["edge", "tiny_head", "tiny_head_decoder", "tiny_cvae", "paper"])
def test_packed_equals_padded_on_real_agents(name):
    model = build(CONFIGS[name], seed=5).eval()
    obs, wind, mask = scene(1)
    gen = lambda: torch.Generator().manual_seed(9)  # noqa: E731
    with torch.no_grad():
        model.pack_agents = True
        packed = model.samples(obs, wind, mask, 3, generator=gen())
        model.pack_agents = False
        padded = model.samples(obs, wind, mask, 3, generator=gen())
    assert packed.shape == padded.shape == (3, 6, 5, 12, 3)
    real = mask[None, :, :, None, None].expand_as(packed)
    torch.testing.assert_close(packed[real], padded[real], rtol=1e-5, atol=1e-5)
    assert torch.isfinite(packed).all()
    # the training pass too (the CVAE's with its posterior draw seeded alike)
    pred = torch.randn(6, 5, 12, 3, generator=gen()).cumsum(2) * 0.2
    with torch.no_grad():
        model.pack_agents = True
        torch.manual_seed(4)
        out = model(obs, wind, mask, pred)
        model.pack_agents = False
        torch.manual_seed(4)
        ref = model(obs, wind, mask, pred)
    out, ref = (o[0] if isinstance(o, tuple) else o for o in (out, ref))
    if out.dim() == 5:
        real = mask[None, :, :, None, None].expand_as(out)
    else:
        real = mask[:, :, None, None].expand_as(out)
    torch.testing.assert_close(out[real], ref[real], rtol=1e-5, atol=1e-5)


def test_the_padding_contents_do_not_reach_real_agents():
    model = build(CONFIGS["edge"], seed=2).eval()
    obs, wind, mask = scene(3)
    pad = ~mask[:, :, None, None]
    garbage_obs = torch.where(pad, torch.randn_like(obs) * 50, obs)
    garbage_wind = torch.where(pad, torch.randn_like(wind) * 50, wind)
    with torch.no_grad():
        a = model.samples(obs, wind, mask, 5)
        b = model.samples(garbage_obs, garbage_wind, mask, 5)
    real = mask[None, :, :, None, None].expand_as(a)
    assert torch.equal(a[real], b[real])
    # and the test can fail: a real agent's input does move its futures
    moved = obs.clone()
    moved[2, 1] += 0.5
    with torch.no_grad():
        c = model.samples(moved, wind, mask, 5)
    assert not torch.allclose(a[:, 2, 1], c[:, 2, 1])
