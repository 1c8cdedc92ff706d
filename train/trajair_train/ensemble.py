"""Issue 17's ensemble question: do several trained models together predict better futures
than the best of them, when their M x K futures are reduced back to K?

If they do, the reduced futures are the targets for distilling the ensemble into one int8
student (the issue's "ensembles distilled into one int8 student"); if they do not, that road
is closed and it says by how much. Measured on validation scenes only.

The reduction: per window, the M x K window-joint futures (every agent's 12 points of one
mode of one model) are clustered into K groups by k-means on the joint trajectory (squared
distance over the window's real agents), started from farthest-point picks; each group's
mean is one of the K futures. That keeps the futures window-joint, so both readings apply
(metrics.py). Also the farthest-point picks alone (k of the candidates themselves, spread
out: diversity rather than averages), and the pooled M x K minimum: the bound no reduction
can pass.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from .checkpoint import load_model
from .data import load_windows
from .evaluate import model_samples
from .metrics import MetricAccumulator


def kmeans_reduce(cands: np.ndarray, mask: np.ndarray, k: int, iters: int = 10) -> np.ndarray:
    """cands (N, B, A, 12, 3), mask (B, A) -> (k, B, A, 12, 3): per window the means of k
    k-means groups of the N joint futures (padded agents ignored)."""
    n, b = cands.shape[:2]
    x = (cands * mask[None, :, :, None, None]).reshape(n, b, -1).transpose(1, 0, 2)  # (B, N, D)
    # Farthest-point start: the candidate nearest the mean, then each next the farthest
    # from those picked.
    mean = x.mean(1, keepdims=True)
    first = ((x - mean) ** 2).sum(-1).argmin(1)  # (B,)
    rows = np.arange(b)
    centers = [x[rows, first]]
    dmin = ((x - centers[0][:, None]) ** 2).sum(-1)
    for _ in range(1, k):
        nxt = dmin.argmax(1)
        centers.append(x[rows, nxt])
        dmin = np.minimum(dmin, ((x - centers[-1][:, None]) ** 2).sum(-1))
    c = np.stack(centers, 1)  # (B, k, D)
    for _ in range(iters):
        d = ((x[:, :, None] - c[:, None]) ** 2).sum(-1)  # (B, N, k)
        assign = d.argmin(-1)  # (B, N)
        onehot = np.eye(k)[assign]  # (B, N, k)
        count = onehot.sum(1)  # (B, k)
        summed = np.einsum("bnk,bnd->bkd", onehot, x)
        c = np.where(count[..., None] > 0, summed / np.maximum(count, 1)[..., None], c)
    return c.transpose(1, 0, 2).reshape(k, b, *cands.shape[2:])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", nargs="+", required=True, help="scene directories or files (validation only)")
    ap.add_argument("--model", action="append", required=True, help="a float checkpoint (best.pt); twice or more")
    ap.add_argument("--k", type=int, default=5)
    ap.add_argument("--stride", type=int, default=4)
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    windows = load_windows(args.data, stride=args.stride)
    models = [load_model(p) for p in args.model]
    for m in models:
        m.eval()
    single = [MetricAccumulator() for _ in models]
    reduced, picked, pooled = MetricAccumulator(), MetricAccumulator(), MetricAccumulator()
    gen = torch.Generator().manual_seed(0)
    for lo in range(0, len(windows), args.batch):
        index = np.arange(lo, min(lo + args.batch, len(windows)))
        outs = []
        for acc, m in zip(single, models):
            s, pred, mask = model_samples(m, windows, index, args.k, gen)
            acc.add_batch(s, pred, mask)
            outs.append(s)
        cands = np.concatenate(outs, 0)
        pooled.add_batch(cands, pred, mask)
        reduced.add_batch(kmeans_reduce(cands, mask, args.k), pred, mask)
        picked.add_batch(kmeans_reduce(cands, mask, args.k, iters=0), pred, mask)
        print(f"\r{index[-1] + 1}/{len(windows)} windows", end="", flush=True)
    print()
    rows = {"windows": len(windows), "k": args.k}
    for p, acc in zip(args.model, single):
        rows[p] = acc.scores().as_dict()
    rows["ensemble_kmeans"] = reduced.scores().as_dict()
    rows["ensemble_farthest_point"] = picked.scores().as_dict()
    rows[f"pooled_min_of_{len(models) * args.k}"] = pooled.scores().as_dict()
    text = json.dumps(rows, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
