"""How well a mode head picks (issue 17): for a checkpoint with `mode_head`, on validation
scenes, the ASCENT reading of (a) each agent's 5 most probable modes (what the model
predicts), (b) modes 0..4 (no head), (c) the best of all its modes (the bound a perfect head
reaches), and how often the head's top 5 holds the agent's best mode, with its mean top
probability. Prints one JSON line.

    python -m trajair_train.modes_report --model checkpoints/RUN/best.pt --data DIR [--stride 8]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from .checkpoint import load_model
from .data import load_windows
from .fit import sample_error
from .metrics import MetricAccumulator, pad_windows


def report(model, windows, k: int = 5) -> dict:
    if not model.cfg.mode_head:
        raise ValueError("modes_report: the model has no mode head")
    obs, pred, wind, mask = pad_windows(windows, np.arange(len(windows)), max(model.cfg.max_agents, int(windows.n_agents.max())))
    t = lambda a: torch.from_numpy(a).float()  # noqa: E731
    o, w, m = t(obs), t(wind), torch.from_numpy(mask)
    model.eval()
    with torch.no_grad():
        every, logits = model(o, w, m)
        top = model.samples(o, w, m, k)

    def reading(samples):
        acc = MetricAccumulator()
        acc.add_batch(samples.double().numpy(), pred, mask)
        s = acc.scores()
        return [s.ascent_ade, s.ascent_fde]

    best = sample_error(every, t(pred), 1.0).argmin(0)  # (B, A), the loss's reading
    order = logits.argsort(-1, descending=True)[..., :k]
    held = (order == best[..., None]).any(-1)[m].float().mean()
    top_p = torch.softmax(logits, -1).max(-1).values[m].mean()
    return {
        "windows": len(windows),
        "head_top": reading(top),
        "first_modes": reading(every[:k]),
        "best_of_all": reading(every),
        "best_held_in_top": float(held),
        "mean_top_probability": float(top_p),
        "modes": model.cfg.n_modes,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", nargs="+", required=True, help="validation scene directories or files")
    ap.add_argument("--stride", type=int, default=8)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    print(json.dumps(report(load_model(args.model), load_windows(args.data, stride=args.stride))))


if __name__ == "__main__":
    main()
