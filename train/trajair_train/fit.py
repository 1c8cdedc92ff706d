"""Batched, seeded training with per-epoch checkpoints, resume and validation selection.

Windows are padded to `max_agents` and masked (metrics.pad_windows). Losses:
* latent = cvae (the reference, trajairnet.md 1.1): RMSE over the (3, 12) future of each
  agent plus the unweighted KLD, summed over the window's agents, mean over windows;
* latent = modes: winner-takes-all on the paper's metric. For each window the mode with the
  lowest window-mean error wins (the joint, shared-z choice of the paper's protocol), and,
  added to it, each agent's own best mode (ASCENT's per-agent reading). The error of a
  sample is ADE + 0.5 FDE in km; a small share `wta_relax` of the loss is spread over the
  losing modes so that no mode is left untrained.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time

import numpy as np
import torch

from .data import load_windows, train_val_split
from .evaluate import evaluate_model
from .metrics import pad_windows
from .model import CONFIGS, ModelConfig, TrajAirNet, build, parameter_count


def padded_tensors(windows, max_agents: int):
    obs, pred, wind, mask = pad_windows(windows, np.arange(len(windows)), max_agents)
    as_t = lambda a: torch.from_numpy(a).float()  # noqa: E731
    return as_t(obs), as_t(pred), as_t(wind), torch.from_numpy(mask)


def sample_error(pred_k: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """(K, B, A, 12, 3) vs (B, A, 12, 3) -> ADE + 0.5 FDE per (K, B, A)."""
    dist = torch.sqrt(((pred_k - truth[None]) ** 2).sum(-1) + 1e-9)
    return dist.mean(-1) + 0.5 * dist[..., -1]


def modes_loss(pred_k, truth, mask, relax: float) -> torch.Tensor:
    err = sample_error(pred_k, truth)  # (K, B, A)
    m = mask[None].float()
    n = mask.sum(-1).clamp_min(1)[None]
    win = (err * m).sum(-1) / n  # (K, B)
    k = err.shape[0]
    weights_win = torch.full_like(win, relax / max(k - 1, 1))
    weights_win.scatter_(0, win.argmin(0, keepdim=True), 1.0 - relax if k > 1 else 1.0)
    joint = (weights_win.detach() * win).sum(0).mean()
    weights_agent = torch.full_like(err, relax / max(k - 1, 1))
    weights_agent.scatter_(0, err.argmin(0, keepdim=True), 1.0 - relax if k > 1 else 1.0)
    per_agent = ((weights_agent.detach() * err).sum(0) * mask).sum() / mask.sum()
    return joint + per_agent


def cvae_loss(pred, mu, logvar, truth, mask) -> torch.Tensor:
    rmse = torch.sqrt(((pred - truth) ** 2).mean((-1, -2)) + 1e-12)  # (B, A)
    kld = -0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(-1)
    return ((rmse + kld) * mask).sum(-1).mean()


def save_checkpoint(path, model, optimizer, epoch, best, meta):
    tmp = path + ".tmp"
    torch.save(
        {
            "epoch": epoch,
            "config": json.loads(model.cfg.to_json()),
            "model_state_dict": model.state_dict(),
            "optimizer_state_dict": optimizer.state_dict() if optimizer else None,
            "best": best,
            "meta": meta,
            "rng": torch.get_rng_state(),
        },
        tmp,
    )
    os.replace(tmp, path)


def load_model(path: str) -> TrajAirNet:
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    model = TrajAirNet(ModelConfig.from_dict(ckpt["config"]))
    model.load_state_dict(ckpt["model_state_dict"])
    model.eval()
    return model


def run_fit(args) -> None:
    torch.set_num_threads(args.threads)
    os.makedirs(args.out, exist_ok=True)
    log = open(os.path.join(args.out, "log.txt"), "a")

    def say(msg: str) -> None:
        print(msg, flush=True)
        log.write(msg + "\n")
        log.flush()

    cfg = CONFIGS[args.config] if args.config in CONFIGS else ModelConfig.from_dict(json.loads(args.config))
    all_train = load_windows(args.train, stride=args.stride, progress=True)
    train_w, val_w = train_val_split(all_train, args.val_fraction, args.seed)
    if len(val_w) == 0:
        # A single scene file (e.g. the smoke run on the test fixture): nothing to hold out.
        val_w = train_w
        print("warning: no scene to hold out; validating on the training windows", file=sys.stderr)
    if args.val_stride > 1:
        val_w = val_w.subset(np.arange(0, len(val_w), args.val_stride))
    max_agents = max(cfg.max_agents, int(all_train.n_agents.max()))
    if max_agents != cfg.max_agents:
        cfg = ModelConfig.from_dict({**json.loads(cfg.to_json()), "max_agents": max_agents})
    say(
        f"fit config={args.config} train={args.train} stride={args.stride}: {len(train_w)} train windows "
        f"({train_w.start[-1]} agents), {len(val_w)} validation windows, max agents {max_agents}"
    )
    obs, pred, wind, mask = padded_tensors(train_w, max_agents)

    model = build(cfg, args.seed)
    say(f"parameters (inference path): {parameter_count(model)}")
    optimizer = torch.optim.Adam(model.parameters(), lr=args.lr)
    steps_per_epoch = math.ceil(len(train_w) / args.batch)
    total_steps = steps_per_epoch * args.epochs

    budget_s = args.time_budget * 60 if args.time_budget else None
    clock = {"elapsed": 0.0, "since": time.time()}

    def progress(step: int) -> float:
        """Share of the run done: by steps, or by the time budget when that is further."""
        done = step / total_steps
        if budget_s:
            done = max(done, (clock["elapsed"] + time.time() - clock["since"]) / budget_s)
        return min(done, 1.0)

    def lr_at(step: int) -> float:
        # Warm-up, then cosine to 5 % of lr; it anneals fully by the end of the time budget.
        warm = min(1.0, (step + 1) / 200)
        return args.lr * warm * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * progress(step))))

    ckpt_path = os.path.join(args.out, "checkpoint.pt")
    best_path = os.path.join(args.out, "best.pt")
    start_epoch, best = 0, {"val_paper_ade": float("inf")}
    if args.resume and os.path.exists(ckpt_path):
        ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        model.load_state_dict(ckpt["model_state_dict"])
        optimizer.load_state_dict(ckpt["optimizer_state_dict"])
        start_epoch, best = ckpt["epoch"] + 1, ckpt["best"]
        clock["elapsed"] = ckpt["meta"].get("elapsed_s", 0.0)
        say(f"resumed after epoch {ckpt['epoch']} (best so far {best})")

    meta = {"command": " ".join(sys.argv), "train": args.train, "stride": args.stride, "seed": args.seed}
    for epoch in range(start_epoch, args.epochs):
        model.train()
        gen = torch.Generator().manual_seed(args.seed * 1000 + epoch)
        perm = torch.randperm(len(train_w), generator=gen)
        t0, total, seen = time.time(), 0.0, 0
        for i in range(steps_per_epoch):
            step = epoch * steps_per_epoch + i
            for group in optimizer.param_groups:
                group["lr"] = lr_at(step)
            if budget_s and progress(step) >= 1.0:
                break
            idx = perm[i * args.batch : (i + 1) * args.batch]
            o, p, w, m = obs[idx], pred[idx], wind[idx], mask[idx]
            if cfg.latent == "modes":
                loss = modes_loss(model.predict(o, w, m, model.modes), p, m, args.wta_relax)
            else:
                recon, mu, logvar = model.cvae_forward(o, w, p, m)
                loss = cvae_loss(recon, mu, logvar, p, m)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if args.clip:
                torch.nn.utils.clip_grad_norm_(model.parameters(), args.clip)
            optimizer.step()
            total += float(loss.detach()) * len(idx)
            seen += len(idx)
            if i % 20 == 0 or i + 1 == steps_per_epoch:
                rate = seen / max(time.time() - t0, 1e-6)
                eta = (len(train_w) - seen) / max(rate, 1e-6)
                print(
                    f"\repoch {epoch} [{seen}/{len(train_w)}] loss {total / seen:.4f} {rate:.0f} win/s eta {eta:.0f}s",
                    end="",
                    file=sys.stderr,
                    flush=True,
                )
        print(file=sys.stderr)
        val = evaluate_model(model, val_w, k=5, seed=args.seed, batch=256)
        is_best = val.paper_ade < best["val_paper_ade"]
        if is_best:
            best = {"val_paper_ade": val.paper_ade, "val_paper_fde": val.paper_fde, "epoch": epoch,
                    "val_ascent_ade": val.ascent_ade, "val_ascent_fde": val.ascent_fde}
        say(
            f"epoch {epoch} loss {total / max(seen, 1):.4f} val paper {val.paper_ade:.4f}/{val.paper_fde:.4f} "
            f"ascent {val.ascent_ade:.4f}/{val.ascent_fde:.4f} lr {lr_at(step):.2e} "
            f"{time.time() - t0:.0f}s{' *best*' if is_best else ''}"
        )
        meta["elapsed_s"] = clock["elapsed"] + time.time() - clock["since"]
        if is_best:
            save_checkpoint(best_path, model, None, epoch, best, meta)
        save_checkpoint(ckpt_path, model, optimizer, epoch, best, meta)
        if progress(step + 1) >= 1.0 and epoch + 1 < args.epochs:
            say(f"time budget of {args.time_budget} min used up after epoch {epoch}")
            break
    say(f"done; best {best}")
