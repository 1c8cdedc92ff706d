"""Command line: `python -m trajair_train fit|eval|export ...` (see docs/training.md)."""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="trajair_train", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    fit = sub.add_parser("fit", help="train a model")
    fit.add_argument("--config", default="m4", help="named configuration (paper, m4, tiny) or a JSON object")
    fit.add_argument("--train", nargs="+", required=True, help="train scene directories or files")
    fit.add_argument("--out", required=True, help="run directory: log.txt, checkpoint.pt, best.pt")
    fit.add_argument("--stride", type=int, default=1, help="training window stride in frames")
    fit.add_argument("--val-fraction", type=float, default=0.15, help="share of train scenes held out")
    fit.add_argument("--val-stride", type=int, default=5, help="keep every n-th validation window")
    fit.add_argument("--epochs", type=int, default=10)
    fit.add_argument("--batch", type=int, default=64, help="windows per step")
    fit.add_argument("--lr", type=float, default=1e-3)
    fit.add_argument("--weight-decay", type=float, default=0.0, help="decoupled (AdamW) weight decay")
    fit.add_argument("--obs-noise-m", type=float, default=0.0,
                     help="std of Gaussian noise added to the observed positions in training, metres")
    fit.add_argument("--rotate-p", type=float, default=0.0,
                     help="share of training windows turned half a turn about the runway midpoint (positions and wind)")
    fit.add_argument("--joint-weight", type=float, default=1.0,
                     help="modes loss: weight of the window-joint best mode (each agent's own best mode weighs 1)")
    fit.add_argument("--fde-weight", type=float, default=0.5, help="modes loss: a sample's error is ADE + this x FDE")
    fit.add_argument("--mode-weight", type=float, default=0.1,
                     help="configs with a mode head: weight of its cross-entropy against each agent's best mode")
    fit.add_argument("--mode-temperature-km", type=float, default=0.0,
                     help="mode head: a soft target, softmax(-error / T) over the modes (0 = the best mode alone)")
    fit.add_argument("--clip", type=float, default=1.0, help="gradient norm clip (0 = off)")
    fit.add_argument("--wta-relax", type=float, default=0.05)
    fit.add_argument("--ema-decay", type=float, default=0.0,
                     help="validate, select and save an exponential moving average of the weights (0 = off)")
    fit.add_argument("--seed", type=int, default=0)
    fit.add_argument("--val-seed", type=int, default=None,
                     help="seed of the validation scene split (default: --seed); fix it to compare seeds")
    fit.add_argument("--threads", type=int, default=1)
    fit.add_argument("--time-budget", type=float, default=0, help="stop after the epoch that passes N minutes")
    fit.add_argument("--resume", action="store_true", help="continue from <out>/checkpoint.pt")
    fit.add_argument("--checkpoint-minutes", type=float, default=10, help="write checkpoint.pt at least this often")
    fit.add_argument("--stop-after", type=float, default=0,
                     help="end this chunk after N minutes with a checkpoint (resume later with --resume)")
    fit.add_argument("--select", choices=["paper", "ascent"], default="paper",
                     help="best.pt by validation paper ADE, or ASCENT-reading ADE + FDE")

    ev = sub.add_parser("eval", help="paper protocol + ASCENT reading + baselines")
    ev.add_argument("--test", nargs="+", required=True)
    ev.add_argument("--model", nargs="*", help="checkpoints (.pt) to evaluate")
    ev.add_argument("--int8", nargs="*", help="exported .tjq8 files, run through the integer simulation")
    ev.add_argument("--nn-train", nargs="*", help="train scenes for the nearest-neighbour baseline")
    ev.add_argument("--nn-stride", type=int, default=1)
    ev.add_argument("--stride", type=int, default=1)
    ev.add_argument("--every", type=int, default=1, help="keep every n-th test window")
    ev.add_argument("--k", type=int, default=5)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--threads", type=int, default=1)
    ev.add_argument("--json", help="also write the figures here")

    ex = sub.add_parser("export", help="int8 model file + golden vectors")
    ex.add_argument("--model", required=True, help="checkpoint (.pt)")
    ex.add_argument("--out", required=True, help="model file to write")
    ex.add_argument("--calib", nargs="+", required=True, help="train scenes for activation calibration")
    ex.add_argument("--calib-windows", type=int, default=2000)
    ex.add_argument("--tanh-range", type=float, default=None, help="cut the calibrated range of each tanh's input to [-T, T] (export.clip_saturating_ranges)")
    ex.add_argument("--golden", help="golden vector file to write")
    ex.add_argument("--golden-windows", type=int, default=8)
    ex.add_argument("--seed", type=int, default=0)
    ex.add_argument("--format-version", type=int, default=2, choices=(1, 2),
                    help="model file format (docs/model-format.md; 1: TCN conv weights in PyTorch's layout)")

    args = parser.parse_args(argv)
    if args.command == "fit":
        from .fit import run_fit

        run_fit(args)
    elif args.command == "eval":
        from .evaluate import run_eval

        run_eval(args)
    else:
        from .export import run_export

        run_export(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
