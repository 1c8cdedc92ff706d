#!/usr/bin/env python3
"""Int8 Rust core vs PyTorch TrajAirNet: same machine, same real inputs, same weights, one run.

Three implementations predict the same scenes (1, 3 and 5 agents, the first 7days1 test
windows with that many agents) as best of 5 samples, each on one thread:

(a) **reference** -- castacks/trajairnet driven as its `test.py` drives it
    (docs/reference/trajairnet.md 1.3 / 1.5): `model.inference(x, z, adj, context)` called
    5 times per scene, once per z ~ N(0, I) of shape [1, 1, 128], each call running the whole
    model (TCN per agent in a Python loop, GAT, decoder and Verlet per agent). The code is
    `train/tests/reference_restatement.py`, a code-independent restatement of those
    semantics that reads a reference-style state_dict; weight norm is recomputed in every
    forward as the reference's weight_norm hook does. **Autograd is on**, as in test.py (no
    `torch.no_grad()`; the weights are leaf tensors with `requires_grad=True`, like the
    reference's nn.Parameters), and the inputs are float32 as test.py's. Dropout is off
    (eval semantics, as `train.py` runs `test()` after `model.eval()`). (a') is the same
    loop under `torch.no_grad()`, to show how much of (a) is autograd bookkeeping.
(b) **optimised PyTorch** -- train/'s `TrajAirNet.samples` of the same weights: agents
    batched, encoder (TCN, wind, GAT) once per scene, decoder for 5 z, `torch.no_grad()`.
(d) **ONNX Runtime** -- the engine a deployment would pick: the same float weights
    exported by `torch.onnx.export` (one graph per scene size: encoder once, the 5 z
    batched through the decoder, as (b)), run by onnxruntime's CPU provider on one thread
    (intra- and inter-op threads 1, all graph optimisations on). Its output is checked
    against (b) on the same z before timing (max difference asserted below 1e-4 km). Needs
    `pip install -r bench/requirements-ort.txt` in train/.venv (not in the training lock:
    nothing at run time or in training uses it); without it, (d) is reported not run.
(c) **Rust int8** -- `core-nostd/examples/bench_scene.rs` on the int8 export of the same
    weights: encoder once, decoder 5 times, one run per matrix path this CPU has (AVX2,
    AVX-VNNI, AVX-512 VNNI, NEON, NEON + sdot, each when the CPU has it; the portable path
    with --portable).

Before timing, (a) is checked against trajair_train's model on the first scene (same z):
both must give the same positions (max difference asserted below 1e-4 km), which proves
they hold the same weights. Reported: minimum and median wall time per scene over REPS
repetitions (Rust 4 x REPS), the load average, and the speedups of every Rust path over
(a) and (b) on the minima. The model is `--model-pt/--model-q8` if given (e.g.
models/paper-7days1.{pt,tjq8}), else a random-weight `paper` model exported here with
train/'s exporter (the speed does not depend on the weights).

  train/.venv/bin/python bench/inference_vs_pytorch.py --data ../shared/data/trajair/7days1/test \
      --reps 30 --model-pt models/paper-7days1.pt --model-q8 models/paper-7days1.tjq8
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
sys.path.insert(0, os.path.join(ROOT, "train", "tests"))

import numpy as np  # noqa: E402
import torch  # noqa: E402

import reference_restatement as ref  # noqa: E402
from trajair_train import export as ex  # noqa: E402
from trajair_train.data import load_windows  # noqa: E402
from trajair_train.metrics import pad_windows  # noqa: E402
from trajair_train.model import CONFIGS, build  # noqa: E402

RUST_PATHS = ["avx2", "avx-vnni", "avx512-vnni", "neon", "neon-dot"]


def pick_scenes(windows, counts):
    return [int(np.flatnonzero(windows.n_agents == n)[0]) for n in counts]


def reference_weights(model):
    """The model's state_dict as the reference checkpoint holds it (same keys, checked by
    train/tests/test_parity.py), float tensors as autograd leaves like nn.Parameters."""
    return {k: (v.detach().clone().float().requires_grad_(True) if v.is_floating_point() else v.clone()) for k, v in model.state_dict().items()}


def minmed(ts):
    ts = sorted(ts)
    return ts[0], ts[len(ts) // 2]


def time_reference(sd, x, ctx, reps, gen, grad=True):
    """test.py's loop for one scene: 5 x model.inference with a fresh z each; autograd on as
    in test.py, or (grad=False) the same loop under torch.no_grad()."""
    ts = []
    with torch.set_grad_enabled(grad):
        for rep in range(reps + 2):
            t0 = time.perf_counter()
            for _ in range(5):
                z = torch.randn([1, 1, 128], generator=gen)
                out = ref.inference(sd, x, z, ctx)
            dt = (time.perf_counter() - t0) * 1e3
            assert out.requires_grad == grad, "autograd recording is not what was asked"
            if rep >= 2:  # two warm-up repetitions
                ts.append(dt)
    return minmed(ts)


def time_optimised(model, o, wd, m, reps, gen):
    ts = []
    with torch.no_grad():
        for _ in range(3):
            model.samples(o, wd, m, 5, generator=gen)
        for _ in range(reps):
            t0 = time.perf_counter()
            model.samples(o, wd, m, 5, generator=gen)
            ts.append((time.perf_counter() - t0) * 1e3)
    return minmed(ts)


class SceneGraph(torch.nn.Module):
    """What (b) and (d) compute for one scene: encoder once, decoder for each of the k z."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, obs, wind, mask, z):
        c, frame = self.model.encode(obs, wind, mask)
        return self.model.decode(z[:, :, None, :], c, obs, frame)


def time_onnxruntime(model, o, wd, m, reps, tmp, n):
    """(d): export the scene graph for n agents, check it against PyTorch, time it."""
    try:
        import onnxruntime as ort
    except ImportError:
        return None
    graph = SceneGraph(model).eval()
    z = torch.randn(5, 1, model.cfg.z_dim, generator=torch.Generator().manual_seed(2))
    path = os.path.join(tmp, f"scene-{n}.onnx")
    torch.onnx.export(graph, (o, wd, m, z), path, dynamo=False, opset_version=18,
                      input_names=["obs", "wind", "mask", "z"], output_names=["positions"])
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
    names = {i.name for i in session.get_inputs()}  # an input the graph does not read is dropped
    feed = {k: v.numpy() for k, v in {"obs": o, "wind": wd, "mask": m, "z": z}.items() if k in names}
    with torch.no_grad():
        want = graph(o, wd, m, z).numpy()
    diff = float(np.abs(session.run(None, feed)[0] - want).max())
    assert diff < 1e-4, f"ONNX Runtime and PyTorch disagree by {diff} km on the {n}-agent scene"
    for _ in range(3):
        session.run(None, feed)
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        session.run(None, feed)
        ts.append((time.perf_counter() - t0) * 1e3)
    return minmed(ts)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, help="a TrajAir test split directory")
    ap.add_argument("--config", default="paper")
    ap.add_argument("--model-pt", help="trained checkpoint (train/ fit output)")
    ap.add_argument("--model-q8", help="its int8 export")
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--agents", default="1,3,5")
    ap.add_argument("--portable", action="store_true", help="also time the portable Rust path")
    args = ap.parse_args()
    if args.config != "paper":
        sys.exit("the reference restatement is the paper configuration only")
    torch.set_num_threads(1)
    windows = load_windows(args.data, stride=10)
    counts = [int(a) for a in args.agents.split(",")]
    chosen = pick_scenes(windows, counts)
    tmp = tempfile.mkdtemp(prefix="trajair-bench-")
    if args.model_pt:
        from trajair_train.checkpoint import load_model

        model = load_model(args.model_pt)
        q8 = args.model_q8
    else:
        model = build(CONFIGS[args.config], seed=0).eval()
        dbl = copy.deepcopy(model).double().eval()
        ranges = ex.calibration_ranges(dbl, windows, 64, 0)
        q8 = os.path.join(tmp, f"{args.config}-random.tjq8")
        ex.write_model_file(ex.QuantizedModel(dbl, ranges), q8)
    model = model.float().eval()
    assert model.cfg.frame == "absolute" and model.cfg.latent == "cvae", "not the paper configuration"
    sd = reference_weights(model)

    scenes, ref_times, nograd_times, opt_times, ort_times = [], [], [], [], []
    for n, w in zip(counts, chosen):
        obs, _, wind, mask = pad_windows(windows, [w], n)
        scenes.append({"obs": np.asarray(obs[0]).tolist(), "wind": np.asarray(wind[0]).tolist()})
        o, wd = (torch.from_numpy(v).float() for v in (obs, wind))
        m = torch.from_numpy(mask)
        # reference layout, as test.py passes them: x (11, 3, A), context (11, 2, A)
        x, ctx = o[0].permute(1, 2, 0).contiguous(), wd[0].permute(1, 2, 0).contiguous()
        if not ref_times:
            z = torch.randn([1, 1, 128], generator=torch.Generator().manual_seed(1))
            want = ref.inference(sd, x, z, ctx).detach()
            with torch.no_grad():
                got = model.predict(o, wd, m, z.reshape(1, 128))[0, 0]
            diff = float((got - want).abs().max())
            assert diff < 1e-4, f"reference restatement and trajair_train disagree by {diff} km: not the same weights"
            print(f"reference restatement == trajair_train model on the {n}-agent scene: max |diff| {diff:.2e} km")
        gen = torch.Generator().manual_seed(0)
        ref_times.append(time_reference(sd, x, ctx, args.reps, gen))
        nograd_times.append(time_reference(sd, x, ctx, args.reps, gen, grad=False))
        opt_times.append(time_optimised(model, o, wd, m, args.reps, gen))
        ort_times.append(time_onnxruntime(model, o, wd, m, args.reps, tmp, n))
    scene_file = os.path.join(tmp, "scenes.json")
    with open(scene_file, "w") as f:
        json.dump(scenes, f)

    build_cmd = ["cargo", "build", "--quiet", "--release", "-p", "trajair-core", "--features", "std", "--example", "bench_scene"]
    subprocess.run(build_cmd, cwd=ROOT, check=True)
    exe = os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "examples", "bench_scene")
    rust = {}
    for p in (["portable"] if args.portable else []) + RUST_PATHS:
        run = subprocess.run([exe, q8, scene_file, str(args.reps * 4), p], cwd=ROOT, capture_output=True, text=True)
        if run.returncode == 3:  # bench_scene refuses a path this CPU lacks
            print(f"Rust path {p}: not run ({run.stderr.strip()})")
            continue
        run.check_returncode()
        rows = [json.loads(line) for line in run.stdout.splitlines()]
        rust[rows[0]["path"]] = rows

    load = os.getloadavg()
    print(
        f"config {args.config}, best of 5 samples, 1 thread, {args.reps} PyTorch / {args.reps * 4} Rust repetitions, "
        f"load average {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min)"
    )
    print("(a) reference = castacks/trajairnet as test.py runs it (restatement, 5 full forwards, autograd on)")
    print("(a') the same reference loop under torch.no_grad() (not how test.py runs it)")
    print("(b) optimised = train/ model: agents batched, encoder once, no_grad")
    print("(c) Rust int8 = core-nostd, encoder once, decoder 5x; one column per matrix path")
    have_ort = all(t is not None for t in ort_times)
    print("(d) ONNX Runtime = the same float weights exported, CPU provider, 1 thread" + ("" if have_ort else ": not run (pip install -r bench/requirements-ort.txt)"))
    names = list(rust)
    head = "agents | (a) reference min / median ms | (a') no_grad min / median ms | (b) optimised min / median ms | "
    head += ("(d) ONNX Runtime min / median ms | " if have_ort else "") + " | ".join(f"Rust {p} min / median ms" for p in names)
    head += " | " + " | ".join(f"(a)/{p}" for p in names) + " | " + " | ".join(f"(a')/{p}" for p in names) + " | " + " | ".join(f"(b)/{p}" for p in names)
    if have_ort:
        head += " | " + " | ".join(f"(d)/{p}" for p in names)
    print(head)
    result = []
    for i, n in enumerate(counts):
        (rmin, rmed), (nmin, nmed), (omin, omed) = ref_times[i], nograd_times[i], opt_times[i]
        cells = [f"{n}", f"{rmin:.3f} / {rmed:.3f}", f"{nmin:.3f} / {nmed:.3f}", f"{omin:.3f} / {omed:.3f}"]
        if have_ort:
            cells.append(f"{ort_times[i][0]:.3f} / {ort_times[i][1]:.3f}")
        cells += [f"{rust[p][i]['min_ms']:.3f} / {rust[p][i]['median_ms']:.3f}" for p in names]
        cells += [f"{rmin / rust[p][i]['min_ms']:.1f}x" for p in names]
        cells += [f"{nmin / rust[p][i]['min_ms']:.1f}x" for p in names]
        cells += [f"{omin / rust[p][i]['min_ms']:.1f}x" for p in names]
        if have_ort:
            cells += [f"{ort_times[i][0] / rust[p][i]['min_ms']:.1f}x" for p in names]
        print(" | ".join(cells))
        result.append(
            {
                "agents": n,
                "reference_min_ms": rmin,
                "reference_median_ms": rmed,
                "reference_no_grad_min_ms": nmin,
                "reference_no_grad_median_ms": nmed,
                "optimised_min_ms": omin,
                "optimised_median_ms": omed,
                "rust": {p: {"min_ms": rust[p][i]["min_ms"], "median_ms": rust[p][i]["median_ms"]} for p in names},
                "speedup_vs_reference": {p: rmin / rust[p][i]["min_ms"] for p in names},
                "speedup_vs_reference_no_grad": {p: nmin / rust[p][i]["min_ms"] for p in names},
                "speedup_vs_optimised": {p: omin / rust[p][i]["min_ms"] for p in names},
            }
        )
        if have_ort:
            result[-1]["onnxruntime_min_ms"], result[-1]["onnxruntime_median_ms"] = ort_times[i]
            result[-1]["speedup_vs_onnxruntime"] = {p: ort_times[i][0] / rust[p][i]["min_ms"] for p in names}
    print(json.dumps({"config": args.config, "load_average": load, "scenes": result}))


if __name__ == "__main__":
    main()
