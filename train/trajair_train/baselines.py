"""The paper's two baselines (TrajAirNet paper, section "Evaluations"):

* constant velocity: the Verlet integration with zero acceleration, p_k = x10 + k (x10 - x0)
  on the 10 s output grid (trajairnet.md 1.7 shows this reproduces the paper's row);
* nearest neighbour: "a nearest neighbour search to find the closest absolute trajectory in
  the training set to the queried trajectory using an L2 metric". We take the L2 distance
  between the 11 observed absolute (x, y, z) points of the query agent and of every
  training agent-window, and predict that training agent's absolute future. K = 1 (the
  paper gives one NN prediction); with K > 1 the K nearest futures are the K samples.
"""

from __future__ import annotations

import numpy as np
import torch


def constant_velocity(obs: np.ndarray) -> np.ndarray:
    """obs (..., 11, 3) -> (..., 12, 3)."""
    x0, x10 = obs[..., 0, :], obs[..., 10, :]
    k = np.arange(1, 13, dtype=obs.dtype).reshape((1,) * (obs.ndim - 2) + (12, 1))
    return x10[..., None, :] + k * (x10 - x0)[..., None, :]


class NearestNeighbour:
    """Exact L2 nearest neighbours over flattened observed trajectories (33 values).

    Distances in float32 (|q|^2 - 2 q.k + |k|^2 as one GEMM per chunk); the neighbours of
    every query are computed once (`prepare`) and reused for K=1 and K=5."""

    def __init__(self, train_obs: np.ndarray, train_pred: np.ndarray) -> None:
        self.keys = torch.from_numpy(train_obs.reshape(len(train_obs), -1)).float()
        self.key_norm = (self.keys.double() ** 2).sum(1).float()
        self.futures = train_pred
        self.cache: dict = {}

    def neighbours(self, obs: np.ndarray, k: int, chunk: int = 1024) -> np.ndarray:
        """obs (n, 11, 3) -> indices (n, k) of the k nearest training agents, nearest first."""
        q_all = torch.from_numpy(obs.reshape(len(obs), -1)).float()
        out = np.zeros((len(obs), k), dtype=np.int64)
        for lo in range(0, len(obs), chunk):
            q = q_all[lo : lo + chunk]
            d2 = (q.double() ** 2).sum(1, keepdim=True).float() - 2 * q @ self.keys.T + self.key_norm[None]
            out[lo : lo + chunk] = torch.topk(d2, k, dim=1, largest=False, sorted=True).indices.numpy()
        return out

    def predict(self, obs: np.ndarray, k: int = 1) -> np.ndarray:
        """obs (n, 11, 3) -> (k, n, 12, 3)."""
        idx = self.neighbours(obs, k)
        return self.futures[idx].transpose(1, 0, 2, 3)
