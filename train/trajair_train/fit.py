"""Batched, seeded training that resumes exactly, with validation selection and DDP.

Windows are padded to `max_agents` and masked (metrics.pad_windows). Losses:
* latent = cvae (the reference, trajairnet.md 1.1): RMSE over the (3, 12) future of each
  agent plus the unweighted KLD, summed over the window's agents, mean over windows;
* latent = modes: winner-takes-all on the paper's metric. For each window the mode with the
  lowest window-mean error wins (the joint, shared-z choice of the paper's protocol), and,
  added to it, each agent's own best mode (ASCENT's per-agent reading). The error of a
  sample is ADE + 0.5 FDE in km; a small share `wta_relax` of the loss is spread over the
  losing modes so that no mode is left untrained.

Resuming is exact: the data order of an epoch is a permutation seeded by (seed, epoch), the
random state of step s (dropout) is seeded by (seed, s, rank), the learning rate is a
function of the step, and a checkpoint (every `--checkpoint-minutes`, at `--stop-after`, on
SIGTERM and at each epoch's end) stores the model, Adam's state, the step and the epoch's
running sums. A run stopped and resumed gives the same weights, bit for bit, as one that
ran through (tests/test_fit.py).

Under `torchrun` (WORLD_SIZE > 1) the model is wrapped in DistributedDataParallel (gloo on
CPU, nccl on CUDA): each global batch of `--batch` windows is split across the ranks, and
each rank's loss is normalised by the global batch's window and agent counts, so the
averaged gradient is the one-process gradient of the same batch. Rank 0 validates, logs and
writes the checkpoints, whose format does not depend on the number of processes.
"""

from __future__ import annotations

import copy
import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist
import torch.nn.functional as F

from .checkpoint import read_checkpoint, save_checkpoint
from .data import load_windows, train_val_split
from .evaluate import evaluate_model
from .metrics import pad_windows
from .model import CONFIGS, ModelConfig, build, parameter_count



def padded_tensors(windows, max_agents: int):
    obs, pred, wind, mask = pad_windows(windows, np.arange(len(windows)), max_agents)
    as_t = lambda a: torch.from_numpy(a).float()  # noqa: E731
    return as_t(obs), as_t(pred), as_t(wind), torch.from_numpy(mask)


# KBTP's runway frame (docs/reference trajairnet.md 2.4): x along the runway from the 08
# threshold (0, 0) to the 26 threshold (1.4595, 0) km. Turning a scene half a turn about the
# runway's midpoint maps runway 26 traffic onto runway 08 traffic and keeps its handedness
# (KBTP flies left traffic both ways), so it is another plausible scene: the augmentation
# of `--rotate-p`.
RUNWAY_MID_X_KM = 1.4595 / 2


def rotate_half_turn(o, p, w, m, flip):
    """Windows `flip` (bool, per window) turned half a turn about the runway midpoint:
    positions (x, y) -> (2 * mid - x, -y), z kept; the wind (an air-mass velocity in the
    same frame) -> (-wx, -wy). Padded agents (mask 0) are left as they are."""
    sel = (flip[:, None] & (m > 0))[:, :, None, None]
    def turn(xyz):
        t = xyz.clone()
        t[..., 0] = 2 * RUNWAY_MID_X_KM - xyz[..., 0]
        t[..., 1] = -xyz[..., 1]
        return torch.where(sel, t, xyz)
    return turn(o), turn(p), torch.where(sel, -w, w)


def sample_error(pred_k: torch.Tensor, truth: torch.Tensor, fde_weight: float = 0.5) -> torch.Tensor:
    """(K, B, A, 12, 3) vs (B, A, 12, 3) -> ADE + fde_weight FDE per (K, B, A)."""
    dist_ = torch.sqrt(((pred_k - truth[None]) ** 2).sum(-1) + 1e-9)
    return dist_.mean(-1) + fde_weight * dist_[..., -1]


def _wta_weights(err: torch.Tensor, relax: float) -> torch.Tensor:
    """1 - relax on the best of dim 0, relax spread over the others (all 1 when K = 1)."""
    k = err.shape[0]
    weights = torch.full_like(err, relax / max(k - 1, 1))
    weights.scatter_(0, err.argmin(0, keepdim=True), 1.0 - relax if k > 1 else 1.0)
    return weights.detach()


def modes_loss(pred_k, truth, mask, relax: float, n_windows=None, n_agents=None, joint_weight: float = 1.0,
               fde_weight: float = 0.5) -> torch.Tensor:
    """`joint_weight` x the joint best mode per window plus each agent's best mode.
    `n_windows`/`n_agents` are the normalisers (the global batch's counts under DDP; this
    batch's by default). The defaults are the committed runs' loss."""
    err = sample_error(pred_k, truth, fde_weight)  # (K, B, A)
    m = mask[None].float()
    per_window = mask.sum(-1).clamp_min(1)[None]
    win = (err * m).sum(-1) / per_window  # (K, B)
    n_windows = win.shape[1] if n_windows is None else n_windows
    n_agents = mask.sum() if n_agents is None else n_agents
    joint = (_wta_weights(win, relax) * win).sum() / n_windows
    per_agent = ((_wta_weights(err, relax) * err).sum(0) * mask).sum() / n_agents
    return joint_weight * joint + per_agent


def mode_head_loss(pred_k, logits, truth, mask, n_agents=None, fde_weight: float = 0.5,
                   temperature_km: float = 0.0) -> torch.Tensor:
    """Cross-entropy of the mode logits (B, A, K) against each real agent's best mode (the
    lowest ADE + fde_weight FDE of pred_k (K, B, A, 12, 3)), mean over agents (`n_agents`
    the normaliser, as in `modes_loss`). With `temperature_km` > 0 the target is soft:
    softmax(-error / temperature) over the modes, so modes within a fraction of the
    temperature of the best share its probability instead of one of them being the answer
    at random (near-ties made the hard target noise: three heads stayed near chance)."""
    err = sample_error(pred_k, truth, fde_weight).detach()  # (K, B, A)
    flat = logits.reshape(-1, logits.shape[-1])
    if temperature_km > 0:
        target = torch.softmax(-err / temperature_km, dim=0).permute(1, 2, 0).reshape(flat.shape)
    else:
        target = err.argmin(0).reshape(-1)
    ce = F.cross_entropy(flat, target, reduction="none")
    n_agents = mask.sum() if n_agents is None else n_agents
    return (ce.reshape(mask.shape) * mask).sum() / n_agents


def cvae_loss(pred, mu, logvar, truth, mask, n_windows=None) -> torch.Tensor:
    rmse = torch.sqrt(((pred - truth) ** 2).mean((-1, -2)) + 1e-12)  # (B, A)
    kld = -0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(-1)
    n_windows = mask.shape[0] if n_windows is None else n_windows
    return ((rmse + kld) * mask).sum() / n_windows


@dataclass
class Distributed:
    """This process's place in a torchrun job (world 1, rank 0 without torchrun)."""

    world: int = 1
    rank: int = 0

    @staticmethod
    def from_env() -> "Distributed":
        world = int(os.environ.get("WORLD_SIZE", "1"))
        if world <= 1:
            return Distributed()
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        dist.init_process_group(backend)
        return Distributed(world=world, rank=dist.get_rank())

    @property
    def main(self) -> bool:
        return self.rank == 0

    def any(self, flag: bool) -> bool:
        """True on every rank when any rank says so (ranks must stop at the same step)."""
        if self.world == 1:
            return flag
        t = torch.tensor([1 if flag else 0])
        dist.all_reduce(t, op=dist.ReduceOp.MAX)
        return bool(t.item())

    def sum(self, values: list) -> list:
        if self.world == 1:
            return values
        t = torch.tensor(values, dtype=torch.float64)
        dist.all_reduce(t)
        return t.tolist()

    def barrier(self) -> None:
        if self.world > 1:
            dist.barrier()

    def close(self) -> None:
        if self.world > 1:
            dist.destroy_process_group()


class WeightAverage:
    """An exponential moving average of the weights (Polyak averaging), updated after every
    optimiser step: `avg = d avg + (1 - d) w`, with `d = min(decay, (1 + n) / (10 + n))` at
    update `n` so the early, far-off weights fade fast. Validation, selection and best.pt use
    the average; training goes on from the raw weights. `n` is the global step, so a resumed
    run (which restores the average from its checkpoint) updates exactly as one straight
    through. Integer buffers are copied, not averaged."""

    def __init__(self, model: torch.nn.Module, decay: float):
        self.decay = decay
        self.model = copy.deepcopy(model)
        for p in self.model.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, model: torch.nn.Module, step: int) -> None:
        d = min(self.decay, (1 + step) / (10 + step))
        for avg, w in zip(self.model.state_dict().values(), model.state_dict().values()):
            if avg.dtype.is_floating_point:
                avg.mul_(d).add_(w, alpha=1 - d)
            else:
                avg.copy_(w)


def selection_score(val, select: str) -> float:
    if select == "ascent":
        return val.ascent_ade + val.ascent_fde
    return val.paper_ade


def run_fit(args) -> None:
    torch.set_num_threads(args.threads)
    ddp = Distributed.from_env()
    os.makedirs(args.out, exist_ok=True)
    log = open(os.path.join(args.out, "log.txt"), "a") if ddp.main else None

    def say(msg: str) -> None:
        if ddp.main:
            print(msg, flush=True)
            log.write(msg + "\n")
            log.flush()

    stop_requested = {"flag": False}
    signal.signal(signal.SIGTERM, lambda *_: stop_requested.__setitem__("flag", True))

    cfg = CONFIGS[args.config] if args.config in CONFIGS else ModelConfig.from_dict(json.loads(args.config))
    all_train = load_windows(args.train, stride=args.stride, progress=ddp.main)
    train_w, val_w = train_val_split(all_train, args.val_fraction, args.seed if args.val_seed is None else args.val_seed)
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
        + (f", {ddp.world} processes" if ddp.world > 1 else "")
    )
    obs, pred, wind, mask = padded_tensors(train_w, max_agents)

    model = build(cfg, args.seed)
    say(f"parameters (inference path): {parameter_count(model)}")
    # Weight decay is decoupled (AdamW); at 0 AdamW's update is Adam's, bit for bit, and its
    # state (the two moments) is the same, so older checkpoints resume under either.
    optimizer = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    steps_per_epoch = math.ceil(len(train_w) / args.batch)
    total_steps = steps_per_epoch * args.epochs

    budget_s = args.time_budget * 60 if args.time_budget else None
    clock = {"elapsed": 0.0, "since": time.time()}

    def run_time() -> float:
        return clock["elapsed"] + time.time() - clock["since"]

    def progress(step: int) -> float:
        """Share of the run done: by steps, or by the time budget when that is further (the
        time budget is the legacy mode of the committed m4 runs; it does not resume exactly)."""
        done = step / total_steps
        if budget_s:
            done = max(done, run_time() / budget_s)
        return min(done, 1.0)

    def lr_at(step: int) -> float:
        # Warm-up, then cosine to 5 % of lr; it anneals fully by the end of the run.
        warm = min(1.0, (step + 1) / 200)
        return args.lr * warm * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * progress(step))))

    average = WeightAverage(model, args.ema_decay) if args.ema_decay else None
    ckpt_path = os.path.join(args.out, "checkpoint.pt")
    best_path = os.path.join(args.out, "best.pt")
    start_epoch, start_step, best = 0, 0, {"score": float("inf"), "val_paper_ade": float("inf")}
    sums = {"total": 0.0, "seen": 0.0, "wall": 0.0}
    if args.resume and os.path.exists(ckpt_path):
        ckpt = read_checkpoint(ckpt_path)
        model.load_state_dict(ckpt["model_state_dict"])
        optimizer.load_state_dict(ckpt["optimizer_state_dict"])
        best = ckpt["best"]
        best.setdefault("score", best.get("val_paper_ade", float("inf")))
        if ckpt.get("step_in_epoch") is None:
            start_epoch = ckpt["epoch"] + 1
        else:
            start_epoch, start_step = ckpt["epoch"], ckpt["step_in_epoch"]
            sums.update(ckpt.get("extra", {}).get("sums", {}))
        if average is not None:
            if "average" not in ckpt.get("extra", {}):
                raise SystemExit("--ema-decay: this checkpoint has no weight average to resume (it was made without --ema-decay)")
            average.model.load_state_dict(ckpt["extra"]["average"])
        clock["elapsed"] = ckpt["meta"].get("elapsed_s", 0.0)
        say(f"resumed at epoch {start_epoch} step {start_step} of {steps_per_epoch} (best so far {best})")

    train_model = model
    if ddp.world > 1:
        train_model = torch.nn.parallel.DistributedDataParallel(model, find_unused_parameters=cfg.reference_extras)

    meta = {"command": " ".join(sys.argv), "train": args.train, "stride": args.stride, "seed": args.seed,
            "processes": ddp.world}
    last_ckpt = time.time()
    chunk_start = time.time()

    def checkpoint(epoch: int, next_step: int | None) -> None:
        meta["elapsed_s"] = run_time()
        if ddp.main:
            extra = {"sums": dict(sums)}
            if average is not None:
                extra["average"] = average.model.state_dict()
            save_checkpoint(ckpt_path, model, optimizer, epoch, best, meta, step_in_epoch=next_step, extra=extra)

    stopped = False
    for epoch in range(start_epoch, args.epochs):
        model.train()
        gen = torch.Generator().manual_seed(args.seed * 1000 + epoch)
        perm = torch.randperm(len(train_w), generator=gen)
        first = start_step if epoch == start_epoch else 0
        if first == 0:
            sums = {"total": 0.0, "seen": 0.0, "wall": 0.0}
        t0 = time.time() - sums["wall"]
        step = epoch * steps_per_epoch + first
        for i in range(first, steps_per_epoch):
            step = epoch * steps_per_epoch + i
            if budget_s and progress(step) >= 1.0:
                break
            # Synchronised decisions (every 20 steps, so the collective costs nothing).
            if i % 20 == 0 and i > first:
                want_stop = stop_requested["flag"] or (
                    args.stop_after and time.time() - chunk_start >= args.stop_after * 60)
                if ddp.any(want_stop):
                    sums["wall"] = time.time() - t0
                    checkpoint(epoch, i)
                    say(f"stopped at epoch {epoch} step {i} of {steps_per_epoch} "
                        f"(run time {run_time() / 60:.1f} min); continue with --resume")
                    stopped = True
                    break
                if ddp.main and time.time() - last_ckpt >= args.checkpoint_minutes * 60:
                    sums["wall"] = time.time() - t0
                    checkpoint(epoch, i)
                    last_ckpt = time.time()
            for group in optimizer.param_groups:
                group["lr"] = lr_at(step)
            torch.manual_seed((args.seed * 1_000_003 + step) * 64 + ddp.rank)
            global_idx = perm[i * args.batch : (i + 1) * args.batch]
            idx = global_idx[ddp.rank :: ddp.world]
            o, p, w, m = obs[idx], pred[idx], wind[idx], mask[idx]
            if args.obs_noise_m:
                # Receiver-like jitter on the observed track only (the futures stay the
                # truth): drawn after the step's seed, so a resumed run draws the same.
                o = o + torch.randn_like(o) * (args.obs_noise_m / 1000.0) * m[:, :, None, None]
            if args.rotate_p:
                # drawn after the step's seed too (and after the noise), so a resume draws the same
                o, p, w = rotate_half_turn(o, p, w, m, torch.rand(len(idx)) < args.rotate_p)
            n_windows, n_agents = len(global_idx), mask[global_idx].sum()
            if cfg.latent == "modes":
                out = train_model(o, w, m)
                futures, logits = out if cfg.mode_head else (out, None)
                loss = modes_loss(futures, p, m, args.wta_relax, n_windows, n_agents,
                                  args.joint_weight, args.fde_weight)
                if logits is not None:
                    loss = loss + args.mode_weight * mode_head_loss(futures, logits, p, m, n_agents, args.fde_weight,
                                                                     args.mode_temperature_km)
            else:
                recon, mu, logvar = train_model(o, w, m, p)
                loss = cvae_loss(recon, mu, logvar, p, m, n_windows)
            optimizer.zero_grad(set_to_none=True)
            # DDP averages gradients over ranks; each rank's loss is its share of the global
            # batch's, so world x share gives the one-process gradient.
            (loss * ddp.world).backward()
            if args.clip:
                torch.nn.utils.clip_grad_norm_(model.parameters(), args.clip)
            optimizer.step()
            if average is not None:
                average.update(model, step)
            sums["total"] += float(loss.detach()) * n_windows
            sums["seen"] += len(idx)  # this rank's windows: the ranks' sum is the global count
            if ddp.main and (i % 20 == 0 or i + 1 == steps_per_epoch):
                rate = sums["seen"] * ddp.world / max(time.time() - t0, 1e-6)
                eta = (len(train_w) - sums["seen"]) / max(rate, 1e-6)
                print(
                    f"\repoch {epoch} [{int(sums['seen']) * ddp.world}/{len(train_w)}] loss {sums['total'] / sums['seen']:.4f} "
                    f"{rate:.0f} win/s eta {eta:.0f}s",
                    end="",
                    file=sys.stderr,
                    flush=True,
                )
        if stopped:
            break
        if ddp.main:
            print(file=sys.stderr)
        total, seen = ddp.sum([sums["total"], sums["seen"]])
        is_best = False
        if ddp.main:
            chosen = model if average is None else average.model
            val = evaluate_model(chosen, val_w, k=5, seed=args.seed, batch=256)
            score = selection_score(val, args.select)
            is_best = score < best["score"]
            if is_best:
                best = {"score": score, "select": args.select, "val_paper_ade": val.paper_ade,
                        "val_paper_fde": val.paper_fde, "epoch": epoch,
                        "val_ascent_ade": val.ascent_ade, "val_ascent_fde": val.ascent_fde}
            say(
                f"epoch {epoch} loss {total / max(seen, 1):.4f} val paper {val.paper_ade:.4f}/{val.paper_fde:.4f} "
                f"ascent {val.ascent_ade:.4f}/{val.ascent_fde:.4f} lr {lr_at(step):.2e} "
                f"{time.time() - t0:.0f}s{' *best*' if is_best else ''}"
            )
            meta["elapsed_s"] = run_time()
            if is_best:
                save_checkpoint(best_path, chosen, None, epoch, best, meta)
        checkpoint(epoch, None)
        last_ckpt = time.time()
        ddp.barrier()
        if budget_s and progress(step + 1) >= 1.0 and epoch + 1 < args.epochs:
            say(f"time budget of {args.time_budget} min used up after epoch {epoch}")
            break
    if not stopped:
        say(f"done; best {best}")
    ddp.close()
