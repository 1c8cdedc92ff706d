"""A minimal, deliberately unbatched re-statement of the reference TrajAirNet semantics
(docs/reference/trajairnet.md 1.3), written from that description, one agent at a time,
with the reference's own layout conventions (symmetric conv padding then chomp, GAT logits
through the concatenated [h_i || h_j] . a, softmax over dim 0, z first in the decoder input,
Verlet from obs[0] and obs[-1]). It reads tensors straight from a reference-style state_dict,
so it shares no code with trajair_train.model.
"""

import torch
import torch.nn.functional as F


def _wn(sd, prefix):
    v, g = sd[prefix + ".weight_v"], sd[prefix + ".weight_g"]
    norm = torch.sqrt((v**2).sum(dim=(1, 2), keepdim=True))
    return g * v / norm


def tcn(sd, prefix, x, n_blocks=3, kernel=4):
    """x (1, C, T)."""
    for i in range(n_blocks):
        d = 2**i
        pad = (kernel - 1) * d
        p = f"{prefix}.network.{i}"
        out = F.conv1d(x, _wn(sd, p + ".conv1"), sd[p + ".conv1.bias"], padding=pad, dilation=d)[:, :, :-pad]
        out = torch.relu(out)
        out = F.conv1d(out, _wn(sd, p + ".conv2"), sd[p + ".conv2.bias"], padding=pad, dilation=d)[:, :, :-pad]
        out = torch.relu(out)
        if p + ".downsample.weight" in sd:
            res = F.conv1d(x, sd[p + ".downsample.weight"], sd[p + ".downsample.bias"])
        else:
            res = x
        x = torch.tanh(out + res)
    return x


def gat_layer(sd, prefix, inp):
    W, a = sd[prefix + ".W"], sd[prefix + ".a"]
    h = torch.mm(inp, W)
    n = h.shape[0]
    pairs = torch.cat([h.repeat(1, n).view(n * n, -1), h.repeat(n, 1)], dim=1).view(n, -1, 2 * h.shape[1])
    e = F.leaky_relu(torch.matmul(pairs, a).squeeze(2), 0.2)
    att = F.softmax(e, dim=0)
    return torch.matmul(att, h)


def encode(sd, x, context, heads=16):
    """x (11, 3, A), context (11, 2, A) as test.py passes them -> list of condition vectors."""
    encs = []
    for agent in range(x.shape[2]):
        xa = x[:, :, agent][None].transpose(1, 2)
        ex = torch.flatten(tcn(sd, "tcn_encoder_x", xa))[None, None, :]
        ca = context[:, :, agent][None].transpose(1, 2)
        ec = F.conv1d(ca, sd["context_conv.weight"], sd["context_conv.bias"])
        ec = torch.relu(F.linear(ec, sd["context_linear.weight"], sd["context_linear.bias"]))
        encs.append(torch.cat([ex, ec], dim=2))
    g = torch.squeeze(torch.stack(encs, dim=2))
    if g.dim() == 1:
        g = g[None]
    hcat = torch.cat([F.elu(gat_layer(sd, f"gat.attention_{i}", g)) for i in range(heads)], dim=1)
    gout = torch.tanh(gat_layer(sd, "gat.out_att", hcat))
    return [torch.cat([encs[a], gout[a][None, None]], dim=2) for a in range(x.shape[2])]


def acc_to_abs(acc, obs):
    """acc (3, 12), obs (11, 3) -> (12, 3)."""
    acc = acc.T
    pred = torch.empty_like(acc)
    pred[0] = 2 * obs[-1] - obs[0] + acc[0]
    pred[1] = 2 * pred[0] - obs[-1] + acc[1]
    for i in range(2, acc.shape[0]):
        pred[i] = 2 * pred[i - 1] - pred[i - 2] + acc[i]
    return pred


def decoder(sd, z, c, layers=3):
    h = torch.cat([z, c], dim=-1)
    for i in range(layers):
        h = torch.tanh(F.linear(h, sd[f"cvae.decoder.MLP.L{i}.weight"], sd[f"cvae.decoder.MLP.L{i}.bias"]))
    return h


def inference(sd, x, z, context):
    """Reference `TrajAirNet.inference`: returns (A, 12, 3) absolute km."""
    conds = encode(sd, x, context)
    out = []
    for agent, c in enumerate(conds):
        h = decoder(sd, z, c).reshape(3, -1)
        acc = F.linear(h, sd["linear_decoder.weight"], sd["linear_decoder.bias"])
        out.append(acc_to_abs(acc, x[:, :, agent]))
    return torch.stack(out)


def posterior(sd, x, y, context):
    """Reference CVAE encoder on TCN_y(y) and the condition: list of (mu, logvar) per agent."""
    conds = encode(sd, x, context)
    out = []
    for agent, c in enumerate(conds):
        ya = y[:, :, agent][None].transpose(1, 2)
        hy = torch.flatten(tcn(sd, "tcn_encoder_y", ya))[None, None, :]
        h = torch.cat([hy, c], dim=-1)
        for i in range(2):
            h = torch.relu(F.linear(h, sd[f"cvae.encoder.MLP.L{i}.weight"], sd[f"cvae.encoder.MLP.L{i}.bias"]))
        mu = F.linear(h, sd["cvae.encoder.linear_means.weight"], sd["cvae.encoder.linear_means.bias"])
        lv = F.linear(h, sd["cvae.encoder.linear_log_var.weight"], sd["cvae.encoder.linear_log_var.bias"])
        out.append((mu.flatten(), lv.flatten()))
    return out


def reference_state_dict(seed=0):
    """A hand-made state_dict with every key (and shape) a castacks/trajairnet default model
    saves under PyTorch 1.9 weight_norm, including the duplicated `net.0` / `net.4` keys and the
    unused gat.bn1 / cvae.linear. Values are random but scaled to keep activations out of
    saturation."""
    gen = torch.Generator().manual_seed(seed)
    sd = {}

    def r(name, *shape, scale=0.1):
        sd[name] = torch.randn(*shape, generator=gen) * scale

    for enc in ("tcn_encoder_x", "tcn_encoder_y"):
        chans = [3, 256, 256, 12]
        for i in range(3):
            cin, cout = chans[i], chans[i + 1]
            p = f"{enc}.network.{i}"
            for conv, c_in in (("conv1", cin), ("conv2", cout)):
                r(f"{p}.{conv}.weight_v", cout, c_in, 4)
                sd[f"{p}.{conv}.weight_g"] = torch.rand(cout, 1, 1, generator=gen) * 0.5 + 0.25
                r(f"{p}.{conv}.bias", cout, scale=0.05)
            for conv, idx in (("conv1", 0), ("conv2", 4)):
                for t in ("weight_g", "weight_v", "bias"):
                    sd[f"{p}.net.{idx}.{t}"] = sd[f"{p}.{conv}.{t}"]
            if cin != cout:
                r(f"{p}.downsample.weight", cout, cin, 1, scale=0.3)
                r(f"{p}.downsample.bias", cout, scale=0.05)
    r("cvae.encoder.MLP.L0.weight", 128, 422, scale=0.05)
    r("cvae.encoder.MLP.L0.bias", 128, scale=0.05)
    r("cvae.encoder.MLP.L1.weight", 128, 128, scale=0.08)
    r("cvae.encoder.MLP.L1.bias", 128, scale=0.05)
    r("cvae.encoder.linear_means.weight", 128, 128, scale=0.08)
    r("cvae.encoder.linear_means.bias", 128, scale=0.05)
    r("cvae.encoder.linear_log_var.weight", 128, 128, scale=0.08)
    r("cvae.encoder.linear_log_var.bias", 128, scale=0.05)
    r("cvae.decoder.MLP.L0.weight", 128, 406, scale=0.05)
    r("cvae.decoder.MLP.L0.bias", 128, scale=0.05)
    r("cvae.decoder.MLP.L1.weight", 128, 128, scale=0.08)
    r("cvae.decoder.MLP.L1.bias", 128, scale=0.05)
    r("cvae.decoder.MLP.L2.weight", 96, 128, scale=0.08)
    r("cvae.decoder.MLP.L2.bias", 96, scale=0.05)
    r("cvae.linear.weight", 278, 128)
    r("cvae.linear.bias", 278)
    for i in range(16):
        r(f"gat.attention_{i}.W", 139, 256, scale=0.05)
        r(f"gat.attention_{i}.a", 512, 1, scale=0.1)
    r("gat.out_att.W", 4096, 139, scale=0.01)
    r("gat.out_att.a", 278, 1, scale=0.1)
    r("gat.bn1.weight", 139)
    r("gat.bn1.bias", 139)
    r("gat.bn1.running_mean", 139)
    sd["gat.bn1.running_var"] = torch.rand(139, generator=gen) + 0.5
    sd["gat.bn1.num_batches_tracked"] = torch.tensor(7)
    r("linear_decoder.weight", 12, 32, scale=0.05)
    r("linear_decoder.bias", 12, scale=0.01)
    r("context_conv.weight", 1, 2, 2)
    r("context_conv.bias", 1)
    r("context_linear.weight", 7, 10, scale=0.05)
    r("context_linear.bias", 7, scale=0.05)
    return sd
