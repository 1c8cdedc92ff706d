"""Test-time augmentation by the half turn (issue 17): does averaging each mode's futures
from the scene and from the scene turned half a turn about the runway midpoint (the
training's `--rotate-p` augmentation, runway 26 traffic as runway 08 traffic; the futures
turned back) predict better than the scene alone? Float, on validation scenes; prints one
JSON line with the ASCENT reading (ADE, FDE) of the scene alone, the turned scene alone and
their per-mode mean.

    python -m trajair_train.half_turn_report --model checkpoints/RUN/best.pt --data DIR [--stride 4]
"""

from __future__ import annotations

import numpy as np
import torch

from .fit import RUNWAY_MID_X_KM, rotate_half_turn
from .metrics import MetricAccumulator, pad_windows
from .validation_cli import run_report


def turn_back(futures: torch.Tensor) -> torch.Tensor:
    """(..., 3) positions turned half a turn about the runway midpoint (its own inverse)."""
    out = futures.clone()
    out[..., 0] = 2 * RUNWAY_MID_X_KM - futures[..., 0]
    out[..., 1] = -futures[..., 1]
    return out


@torch.no_grad()
def report(model, windows, k: int = 5, batch: int = 512) -> dict:
    model.eval()
    accs = {name: MetricAccumulator() for name in ("scene", "turned", "mean")}
    for lo in range(0, len(windows), batch):
        index = np.arange(lo, min(lo + batch, len(windows)))
        obs, pred, wind, mask = pad_windows(windows, index, max(model.cfg.max_agents, int(windows.n_agents[index].max())))
        o, w, m = torch.from_numpy(obs).float(), torch.from_numpy(wind).float(), torch.from_numpy(mask)
        plain = model.samples(o, w, m, k)
        # (the futures argument is not used for the turn of the inputs; the observed track stands in)
        o2, _, w2 = rotate_half_turn(o, o, w, m.float(), torch.ones(len(index), dtype=torch.bool))
        turned = turn_back(model.samples(o2, w2, m, k))
        for name, s in (("scene", plain), ("turned", turned), ("mean", 0.5 * (plain + turned))):
            accs[name].add_batch(s.double().numpy(), pred, mask)
    out = {"windows": len(windows)}
    for name, acc in accs.items():
        s = acc.scores()
        out[name] = [s.ascent_ade, s.ascent_fde]
    return out


def main(argv=None) -> None:
    run_report(__doc__, report, 4, argv)


if __name__ == "__main__":
    main()
