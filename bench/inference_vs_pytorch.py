#!/usr/bin/env python3
"""Int8 Rust core vs the reference PyTorch TrajAirNet, same machine, same inputs, one run.

For each scene (1, 3 and 5 agents, real 7days1 test windows) both sides do a best-of-5
prediction: the TCN, wind and GAT stages once and the decoder for 5 latent samples
(`TrajAirNet.samples` of train/, float32, torch.no_grad, 1 thread; the Rust side
`core-nostd/examples/bench_scene.rs`, 1 thread, AVX2 kernel when the CPU has it). Reported:
the minimum and median wall time over REPS repetitions and the speedup (PyTorch / Rust, on
the minima). The model is the `paper` configuration: `--model-pt/--model-q8` if given
(e.g. models/paper-7days1.{pt,tjq8}), else a random-weight paper model exported here with
train/'s exporter (the speed does not depend on the weights).

  train/.venv/bin/python bench/inference_vs_pytorch.py --data ../shared/data/trajair/7days1/test
"""
import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "train"))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from trajair_train import export as ex  # noqa: E402
from trajair_train.data import load_windows  # noqa: E402
from trajair_train.metrics import pad_windows  # noqa: E402
from trajair_train.model import CONFIGS, build  # noqa: E402


def pick_scenes(windows, counts):
    out = []
    for n in counts:
        idx = int(np.flatnonzero(windows.n_agents == n)[0])
        out.append(idx)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, help="a TrajAir test split directory")
    ap.add_argument("--config", default="paper")
    ap.add_argument("--model-pt", help="trained checkpoint (train/ fit output)")
    ap.add_argument("--model-q8", help="its int8 export")
    ap.add_argument("--reps", type=int, default=50)
    ap.add_argument("--agents", default="1,3,5")
    args = ap.parse_args()
    torch.set_num_threads(1)
    windows = load_windows(args.data, stride=10)
    counts = [int(a) for a in args.agents.split(",")]
    chosen = pick_scenes(windows, counts)
    tmp = tempfile.mkdtemp(prefix="trajair-bench-")
    if args.model_pt:
        from trajair_train.fit import load_model

        model = load_model(args.model_pt)
        q8 = args.model_q8
    else:
        model = build(CONFIGS[args.config], seed=0).eval()
        dbl = copy.deepcopy(model).double().eval()
        ranges = ex.calibration_ranges(dbl, windows, 64, 0)
        q8 = os.path.join(tmp, f"{args.config}-random.tjq8")
        ex.write_model_file(ex.QuantizedModel(dbl, ranges), q8)
    model = model.float().eval()
    scenes = []
    torch_times = []
    for w in chosen:
        obs, _, wind, mask = pad_windows(windows, [w], int(windows.n_agents[w]))
        scenes.append({"obs": np.asarray(obs[0]).tolist(), "wind": np.asarray(wind[0]).tolist()})
        o, wd = (torch.from_numpy(v).float() for v in (obs, wind))
        m = torch.from_numpy(mask)
        gen = torch.Generator().manual_seed(0)
        ts = []
        with torch.no_grad():
            for _ in range(5):
                model.samples(o, wd, m, 5, generator=gen)
            for _ in range(args.reps):
                t0 = time.perf_counter()
                model.samples(o, wd, m, 5, generator=gen)
                ts.append((time.perf_counter() - t0) * 1e3)
        ts.sort()
        torch_times.append((ts[0], ts[len(ts) // 2]))
    scene_file = os.path.join(tmp, "scenes.json")
    with open(scene_file, "w") as f:
        json.dump(scenes, f)
    cmd = ["cargo", "run", "--quiet", "--release", "-p", "trajair-core", "--features", "std", "--example", "bench_scene", "--", q8, scene_file, str(args.reps * 4)]
    rust = [json.loads(line) for line in subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout.splitlines()]
    load = os.getloadavg()[0]
    print(f"config {args.config}, {args.reps} PyTorch / {args.reps * 4} Rust repetitions, best of 5 samples, 1 thread, load average {load:.1f}")
    print("agents | PyTorch min / median ms | Rust int8 min / median ms (path) | speedup (min)")
    result = []
    for n, (tmin, tmed), r in zip(counts, torch_times, rust):
        sp = tmin / r["min_ms"]
        print(f"{n} | {tmin:.3f} / {tmed:.3f} | {r['min_ms']:.3f} / {r['median_ms']:.3f} ({r['path']}) | {sp:.1f}x")
        result.append({"agents": n, "torch_min_ms": tmin, "torch_median_ms": tmed, "rust_min_ms": r["min_ms"], "rust_median_ms": r["median_ms"], "path": r["path"], "speedup": sp})
    print(json.dumps({"config": args.config, "load_average": load, "scenes": result}))


if __name__ == "__main__":
    main()
