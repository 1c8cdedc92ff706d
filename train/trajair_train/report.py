"""Markdown results tables from the JSON files `eval --json` writes (models/results/)."""

from __future__ import annotations

import json
import os
import sys

SPLITS = ("7days1", "7days2", "7days3")
PAPER = {"TrajAirNet (paper, Table I)": ("0.73/1.42", "0.81/1.63", "0.86/1.72"),
         "Constant velocity (paper)": ("1.79/4.08", "1.90/4.31", "1.92/4.30"),
         "Nearest neighbour (paper)": ("3.13/2.70", "1.92/1.99", "3.41/2.69")}


def label(key: str) -> str:
    base = os.path.basename(key)
    names = {
        "constant_velocity": "Constant velocity (ours, same windows)",
        "nearest_neighbour_k1": "Nearest neighbour, K=1 (ours)",
        "nearest_neighbour_k5": "Nearest neighbour, 5 nearest (ours)",
    }
    if key in names:
        return names[key]
    kind = "int8 (integer simulation)" if base.endswith(".tjq8") else "float"
    return f"`{base.rsplit('.', 1)[0]}` {kind}"


def collect(results_dir: str) -> dict:
    rows: dict = {}
    for split in SPLITS:
        for name in sorted(os.listdir(results_dir)):
            if not (name.endswith(f"-{split}.json") or f"-{split}-" in name):
                continue
            data = json.load(open(os.path.join(results_dir, name)))
            for key, value in data.items():
                if isinstance(value, dict):
                    rows.setdefault(label(key), {})[split] = value
    return rows


def table(rows: dict, reading: str) -> str:
    out = [f"| method ({reading} reading, km) | " + " | ".join(SPLITS) + " |", "|---|" + "---|" * len(SPLITS)]
    if reading == "paper":
        for name, cells in PAPER.items():
            out.append(f"| {name} | " + " | ".join(cells) + " |")
    for name, per_split in rows.items():
        cells = []
        for split in SPLITS:
            r = per_split.get(split)
            cells.append(f"{r[reading + '_ade']:.3f}/{r[reading + '_fde']:.3f}" if r else "-")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    results_dir = (argv or sys.argv[1:] or ["models/results"])[0]
    rows = collect(results_dir)
    print(table(rows, "paper"))
    print()
    print(table(rows, "ascent"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
