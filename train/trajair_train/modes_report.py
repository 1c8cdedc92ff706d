"""How well a mode head picks (issue 17): for a checkpoint with `mode_head`, on validation
scenes, the ASCENT reading of (a) each agent's 5 most probable modes (what the model
predicts), (b) modes 0..4 (no head), (c) the best of all its modes (the bound a perfect head
reaches), (d) 5 picked by the head with non-maximum suppression of endpoints (the most
probable first, then each next the most probable whose endpoint is at least d km from every
one picked, the most probable left once none is: probability and coverage, as query-based
decoders pick), and how often the head's top 5 holds the agent's best mode, with its mean
top probability. Prints one JSON line.

    python -m trajair_train.modes_report --model checkpoints/RUN/best.pt --data DIR [--stride 8]
"""

from __future__ import annotations

import numpy as np
import torch

from .fit import sample_error
from .metrics import MetricAccumulator, pad_windows
from .validation_cli import run_report


def nms_pick(end: np.ndarray, logits: np.ndarray, k: int, d_km: float) -> np.ndarray:
    """end (M, B, A, 2) endpoints, logits (B, A, M) -> (k, B, A) mode indices: by probability,
    skipping a mode whose endpoint is within d_km of one already picked while others are
    left (then the most probable left)."""
    m, b, a = end.shape[:3]
    order = np.argsort(-logits, -1, kind="stable")  # (B, A, M)
    picked = np.zeros((k, b, a), dtype=np.int64)
    for bi in range(b):
        for ai in range(a):
            chosen: list[int] = []
            for i in order[bi, ai]:
                if len(chosen) == k:
                    break
                if all(np.hypot(*(end[i, bi, ai] - end[j, bi, ai])) >= d_km for j in chosen):
                    chosen.append(int(i))
            for i in order[bi, ai]:
                if len(chosen) == k:
                    break
                if int(i) not in chosen:
                    chosen.append(int(i))
            picked[:, bi, ai] = chosen
    return picked


def report(model, windows, k: int = 5, nms_km=(1.0, 2.0)) -> dict:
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

    every_np = every.double().numpy()
    lg = logits.numpy()
    nms = {}
    for d in nms_km:
        pick = nms_pick(every_np[:, :, :, -1, :2], lg, k, d)
        nms[str(d)] = reading(torch.from_numpy(np.take_along_axis(every_np, pick[..., None, None], 0)))
    best = sample_error(every, t(pred), 1.0).argmin(0)  # (B, A), the loss's reading
    order = logits.argsort(-1, descending=True)[..., :k]
    held = (order == best[..., None]).any(-1)[m].float().mean()
    top_p = torch.softmax(logits, -1).max(-1).values[m].mean()
    return {
        "windows": len(windows),
        "head_top": reading(top),
        "first_modes": reading(every[:k]),
        "best_of_all": reading(every),
        "nms_top_by_km": nms,
        "best_held_in_top": float(held),
        "mean_top_probability": float(top_p),
        "modes": model.cfg.n_modes,
    }


def main(argv=None) -> None:
    run_report(__doc__, report, 8, argv)


if __name__ == "__main__":
    main()
