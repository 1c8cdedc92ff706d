"""ADE/FDE in the two readings used in the literature.

Paper reading (castacks/trajairnet `test.py`, docs/reference/trajairnet.md 1.6): 3-D
Euclidean error in km; per sample the errors are averaged over the window's agents; the
sample with the lowest window-mean ADE is kept and its FDE reported; averaged over windows.

ASCENT reading (arXiv 2603.16550 `test.py`, trajairnet.md 4.4): per agent, minADE over the
K samples and, separately, minFDE over the K samples; averaged over agent-windows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Scores:
    paper_ade: float
    paper_fde: float
    ascent_ade: float
    ascent_fde: float
    windows: int
    agent_windows: int

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class MetricAccumulator:
    """Accumulates predictions of shape (K, n_agents, 12, 3) window by window."""

    def __init__(self) -> None:
        self.window_ade_sum = 0.0
        self.window_fde_sum = 0.0
        self.agent_ade_sum = 0.0
        self.agent_fde_sum = 0.0
        self.windows = 0
        self.agent_windows = 0

    def add_batch(self, samples: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> None:
        """samples (K, B, A, 12, 3), truth (B, A, 12, 3), mask (B, A) bool (padded agents False)."""
        err = np.sqrt(((samples - truth[None]) ** 2).sum(-1))  # (K, B, A, 12)
        ade = err.mean(-1)  # (K, B, A)
        fde = err[..., -1]
        m = mask[None].astype(np.float64)
        n = mask.sum(-1)  # (B,)
        if np.any(n == 0):
            raise ValueError("window without agents")
        win_ade = (ade * m).sum(-1) / n  # (K, B)
        win_fde = (fde * m).sum(-1) / n
        best = np.argmin(win_ade, axis=0)  # first minimum, as torch/numpy argmin
        cols = np.arange(win_ade.shape[1])
        self.window_ade_sum += float(win_ade[best, cols].sum())
        self.window_fde_sum += float(win_fde[best, cols].sum())
        self.windows += win_ade.shape[1]
        self.agent_ade_sum += float((ade.min(0) * mask).sum())
        self.agent_fde_sum += float((fde.min(0) * mask).sum())
        self.agent_windows += int(mask.sum())

    def scores(self) -> Scores:
        w, a = max(self.windows, 1), max(self.agent_windows, 1)
        return Scores(
            paper_ade=self.window_ade_sum / w,
            paper_fde=self.window_fde_sum / w,
            ascent_ade=self.agent_ade_sum / a,
            ascent_fde=self.agent_fde_sum / a,
            windows=self.windows,
            agent_windows=self.agent_windows,
        )


def pad_windows(windows, index, max_agents: int):
    """Pad windows `index` of a `Windows` to (B, A) arrays.

    Returns obs (B, A, 11, 3), pred (B, A, 12, 3), wind (B, A, 11, 2), mask (B, A).
    Windows with more than max_agents agents raise: the caller chooses max_agents from the
    data (it is 5 on the public copy)."""
    index = np.asarray(index)
    b = len(index)
    obs = np.zeros((b, max_agents, 11, 3))
    pred = np.zeros((b, max_agents, 12, 3))
    wind = np.zeros((b, max_agents, 11, 2))
    mask = np.zeros((b, max_agents), dtype=bool)
    for row, w in enumerate(index):
        lo, hi = windows.start[w], windows.start[w + 1]
        n = hi - lo
        if n > max_agents:
            raise ValueError(f"window {w} has {n} agents > max_agents {max_agents}")
        obs[row, :n] = windows.obs[lo:hi]
        pred[row, :n] = windows.pred[lo:hi]
        wind[row, :n] = windows.wind[lo:hi]
        mask[row, :n] = True
        if n < max_agents:
            # Repeat the first agent into the padding so padded rows stay finite and
            # well-conditioned; the mask excludes them everywhere.
            obs[row, n:] = windows.obs[lo]
            pred[row, n:] = windows.pred[lo]
            wind[row, n:] = windows.wind[lo]
    return obs, pred, wind, mask
