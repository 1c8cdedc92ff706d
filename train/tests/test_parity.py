"""The `paper` configuration loads a castacks/trajairnet-style state_dict strictly and gives
the reference outputs (re-stated independently in reference_restatement.py)."""

import torch

import reference_restatement as ref
from trajair_train.model import CONFIGS, TrajAirNet


def _inputs(a, seed):
    g = torch.Generator().manual_seed(seed)
    # Plausible runway-frame km: positions a few km out, 10 s of ~0.5 km travel, wind m/s.
    start = torch.randn(a, 3, generator=g) * torch.tensor([2.0, 2.0, 0.1]) + torch.tensor([0.0, 0.0, 0.5])
    vel = torch.randn(a, 3, generator=g) * torch.tensor([0.05, 0.05, 0.002])
    t = torch.arange(11.0)[None, :, None]
    obs = start[:, None] + vel[:, None] * t + 0.005 * torch.randn(a, 11, 3, generator=g)
    wind = torch.randn(a, 1, 2, generator=g).expand(a, 11, 2) * 4
    pred = obs[:, -1:] + vel[:, None] * torch.arange(10.0, 121.0, 10)[None, :, None]
    return obs, wind.contiguous(), pred


def _model():
    model = TrajAirNet(CONFIGS["paper"])
    sd = ref.reference_state_dict(seed=1)
    model.load_state_dict(sd, strict=True)
    model.eval()
    return model, sd


def test_reference_state_dict_has_exactly_our_keys():
    model = TrajAirNet(CONFIGS["paper"])
    ours = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    theirs = {k: tuple(v.shape) for k, v in ref.reference_state_dict().items()}
    assert ours == theirs


def test_inference_matches_reference_for_several_agent_counts():
    model, sd = _model()
    for a in (1, 2, 3, 5):
        obs, wind, _ = _inputs(a, seed=a)
        z = torch.randn(1, 1, 128, generator=torch.Generator().manual_seed(10 + a))
        # Reference tensors as test.py passes them: (11, 3, A) and (11, 2, A).
        expected = ref.inference(sd, obs.permute(1, 2, 0), z, wind.permute(1, 2, 0))
        mask = torch.ones(1, a, dtype=torch.bool)
        got = model.predict(obs[None], wind[None], mask, z.reshape(1, 128))[0, 0]
        assert expected.abs().max() > 0.1
        assert torch.allclose(got, expected, atol=2e-5, rtol=1e-5), (a, (got - expected).abs().max())


def test_padding_is_masked_in_dim0_softmax():
    model, sd = _model()
    obs, wind, _ = _inputs(3, seed=7)
    z = torch.randn(2, 128, generator=torch.Generator().manual_seed(3))
    pad = 5
    obs_p = torch.cat([obs, obs[:1].expand(pad - 3, 11, 3) + 3.0])[None]
    wind_p = torch.cat([wind, wind[:1].expand(pad - 3, 11, 2)])[None]
    mask = torch.tensor([[True, True, True, False, False]])
    got = model.predict(obs_p, wind_p, mask, z)[:, 0, :3]
    for k in range(2):
        expected = ref.inference(sd, obs.permute(1, 2, 0), z[k].reshape(1, 1, 128), wind.permute(1, 2, 0))
        assert torch.allclose(got[k], expected, atol=2e-5, rtol=1e-5)
    # Without the mask the padded agents would change the result.
    unmasked = model.predict(obs_p, wind_p, torch.ones(1, pad, dtype=torch.bool), z)[:, 0, :3]
    assert (unmasked - got).abs().max() > 1e-4


def test_cvae_posterior_matches_reference():
    model, sd = _model()
    obs, wind, pred = _inputs(2, seed=4)
    mask = torch.ones(1, 2, dtype=torch.bool)
    _, mu, logvar = model.cvae_forward(obs[None], wind[None], pred[None], mask)
    expected = ref.posterior(sd, obs.permute(1, 2, 0), pred.permute(1, 2, 0), wind.permute(1, 2, 0))
    for a, (m, lv) in enumerate(expected):
        assert torch.allclose(mu[0, a], m, atol=2e-5)
        assert torch.allclose(logvar[0, a], lv, atol=2e-5)


def test_zero_acceleration_is_constant_velocity():
    model, _ = _model()
    with torch.no_grad():
        model.linear_decoder.weight.zero_()
        model.linear_decoder.bias.zero_()
    obs, wind, _ = _inputs(2, seed=5)
    out = model.predict(obs[None], wind[None], torch.ones(1, 2, dtype=torch.bool), torch.zeros(1, 128))[0, 0]
    k = torch.arange(1.0, 13.0)[None, :, None]
    cv = obs[:, 10:11] + k * (obs[:, 10:11] - obs[:, 0:1])
    assert torch.allclose(out, cv, atol=1e-5)


def test_paper_parameter_counts():
    """trajairnet.md 1.4: 2,985,592 trainable in all, 2,037,200 on the inference path (g kept)."""
    from trajair_train.model import parameter_count

    model = TrajAirNet(CONFIGS["paper"])
    assert sum(p.numel() for p in model.parameters()) == 2_985_592
    assert parameter_count(model) == 2_037_200


def test_cvae_samples_draw_one_z_per_window_shared_by_its_agents():
    model, _ = _model()
    obs, wind, _ = _inputs(2, seed=9)
    batch_obs = torch.stack([obs, obs])  # two identical windows
    batch_wind = torch.stack([wind, wind])
    mask = torch.ones(2, 2, dtype=torch.bool)
    gen = torch.Generator().manual_seed(0)
    out = model.samples(batch_obs, batch_wind, mask, 3, generator=gen)
    assert out.shape == (3, 2, 2, 12, 3)
    # Different windows get different draws even when their inputs are equal.
    assert (out[:, 0] - out[:, 1]).abs().max() > 1e-6
    # Same seed, same samples.
    again = model.samples(batch_obs, batch_wind, mask, 3, generator=torch.Generator().manual_seed(0))
    assert torch.equal(out, again)
