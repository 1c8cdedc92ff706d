"""Evaluation with the paper's protocol (best of N, window-joint) and ASCENT's reading, for a
model and for the constant-velocity and nearest-neighbour baselines on the same windows."""

from __future__ import annotations

import json

import numpy as np
import torch

from .baselines import NearestNeighbour, constant_velocity
from .data import load_windows
from .metrics import MetricAccumulator, Scores, pad_windows


@torch.no_grad()
def model_samples(model, windows, index, k: int, generator) -> tuple:
    max_agents = max(model.cfg.max_agents, int(windows.n_agents[index].max()))
    obs, pred, wind, mask = pad_windows(windows, index, max_agents)
    t = lambda a: torch.from_numpy(a).float()  # noqa: E731
    out = model.samples(t(obs), t(wind), torch.from_numpy(mask), k, generator=generator)
    return out.double().numpy(), pred, mask


@torch.no_grad()
def evaluate_model(model, windows, k: int = 5, seed: int = 0, batch: int = 512) -> Scores:
    """Best-of-k; for latent=cvae one z ~ N(0, I) per sample shared by the window's agents,
    drawn from a generator seeded with `seed` (deterministic); for latent=modes sample i is mode i."""
    was_training = model.training
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    acc = MetricAccumulator()
    for lo in range(0, len(windows), batch):
        index = np.arange(lo, min(lo + batch, len(windows)))
        samples, pred, mask = model_samples(model, windows, index, k, gen)
        acc.add_batch(samples, pred, mask)
    model.train(was_training)
    return acc.scores()


def evaluate_baseline(windows, predict, batch: int = 4096) -> Scores:
    """predict(obs (n, 11, 3)) -> (K, n, 12, 3) per agent."""
    acc = MetricAccumulator()
    max_agents = int(windows.n_agents.max())
    for lo in range(0, len(windows), batch):
        index = np.arange(lo, min(lo + batch, len(windows)))
        obs, pred, _, mask = pad_windows(windows, index, max_agents)
        valid = predict(obs[mask])  # only real agents: (K, n_valid, 12, 3)
        samples = np.zeros((valid.shape[0],) + pred.shape)
        samples[:, mask] = valid
        acc.add_batch(samples, pred, mask)
    return acc.scores()


def run_eval(args) -> None:
    from .checkpoint import load_model

    torch.set_num_threads(args.threads)
    windows = load_windows(args.test, stride=args.stride)
    if args.every > 1:
        windows = windows.subset(np.arange(0, len(windows), args.every))
    rows = {"windows": len(windows), "agent_windows": int(windows.start[-1])}
    rows["constant_velocity"] = evaluate_baseline(windows, lambda o: constant_velocity(o)[None]).as_dict()
    if args.nn_train:
        train = load_windows(args.nn_train, stride=args.nn_stride)
        nn_search = NearestNeighbour(train.obs, train.pred)
        # One neighbour search over all test agents, in the order evaluate_baseline asks.
        test_obs = windows.obs
        order = {}
        nearest = nn_search.neighbours(test_obs, args.k)
        for i, key in enumerate(map(bytes, np.ascontiguousarray(test_obs).reshape(len(test_obs), -1).view(np.uint8))):
            order.setdefault(key, i)

        def lookup(o, k):
            rows_ = [order[bytes(np.ascontiguousarray(x).view(np.uint8))] for x in o]
            return train.pred[nearest[rows_, :k]].transpose(1, 0, 2, 3)

        rows["nearest_neighbour_k1"] = evaluate_baseline(windows, lambda o: lookup(o, 1)).as_dict()
        rows[f"nearest_neighbour_k{args.k}"] = evaluate_baseline(windows, lambda o: lookup(o, args.k)).as_dict()
    for path in args.int8 or []:
        from .export import LoadedModel, int8_samples

        qm = LoadedModel(open(path, "rb").read())
        acc = MetricAccumulator()
        for lo in range(0, len(windows), 256):
            index = np.arange(lo, min(lo + 256, len(windows)))
            obs, pred, wind, mask = pad_windows(windows, index, int(windows.n_agents[index].max()))
            acc.add_batch(int8_samples(qm, obs, wind, mask, args.k, args.seed), pred, mask)
        rows[path] = acc.scores().as_dict()
    for path in args.model or []:
        model = load_model(path)
        rows[path] = evaluate_model(model, windows, k=args.k, seed=args.seed).as_dict()
    text = json.dumps(rows, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
