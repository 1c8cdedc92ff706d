"""The command line the validation-scene reports share (`modes_report`, `half_turn_report`):
a float checkpoint and scene directories in, one JSON line of the report out, on one thread."""

from __future__ import annotations

import argparse
import json

import torch

from .checkpoint import load_model
from .data import load_windows


def run_report(doc: str, report, default_stride: int, argv=None) -> None:
    """Parses --model, --data, --stride and prints report(model, windows) as JSON."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", nargs="+", required=True, help="validation scene directories or files")
    ap.add_argument("--stride", type=int, default=default_stride)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    print(json.dumps(report(load_model(args.model), load_windows(args.data, stride=args.stride))))
