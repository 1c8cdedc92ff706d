"""Checkpoint files: the one place that writes and reads `.pt` files.

fit, evaluate and export all sit above this module (fit writes, the other two read), so none
of them imports another to reach a checkpoint. A checkpoint holds the config (JSON), the
state_dict, and for a training checkpoint the optimiser, the position in the run (epoch and
step within it), the best validation so far and the run's metadata. Written atomically
(tmp + rename), so a run killed mid-write keeps its previous checkpoint.
"""

from __future__ import annotations

import json
import os

import torch

from .model import ModelConfig, TrajAirNet


def save_checkpoint(path, model, optimizer, epoch, best, meta, step_in_epoch=None, extra=None):
    """`epoch` is the epoch the checkpoint belongs to; `step_in_epoch` the next step to run in it
    (None: the epoch is complete)."""
    tmp = path + ".tmp"
    torch.save(
        {
            "epoch": epoch,
            "step_in_epoch": step_in_epoch,
            "config": json.loads(model.cfg.to_json()),
            "model_state_dict": model.state_dict(),
            "optimizer_state_dict": optimizer.state_dict() if optimizer else None,
            "best": best,
            "meta": meta,
            "extra": extra or {},
        },
        tmp,
    )
    os.replace(tmp, path)


def read_checkpoint(path: str) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)


def load_model(path: str) -> TrajAirNet:
    ckpt = read_checkpoint(path)
    model = TrajAirNet(ModelConfig.from_dict(ckpt["config"]))
    model.load_state_dict(ckpt["model_state_dict"])
    model.eval()
    return model
