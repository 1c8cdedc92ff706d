#!/usr/bin/env python3
"""AArch64 instructions per multiply-accumulate of one int8 prediction, counted under
qemu-user (emulated timings mean nothing; instruction counts are exact and CPU-independent).

`core-nostd/examples/bench_scene` (cross-built for aarch64) runs one scene REPS times on a
forced matrix path; qemu logs every translated block (`-d in_asm`) and every block it
executes (`-d exec,nochain`: no chaining, so each execution is logged). The instructions
executed are the sum over executed blocks of their lengths. Two runs, REPS = 1 and
REPS = 1 + N, differ by exactly N predictions (start-up, model parse and output are the same),
so (count(1 + N) - count(1)) / (N * MACs) is the instructions per MAC of a prediction.

    cargo build --release -p trajair-core --example bench_scene --target aarch64-unknown-linux-gnu
    python3 bench/qemu_insn_count.py --scene 1 [--paths portable,neon,neon-dot]

(needs qemu-aarch64 and /usr/aarch64-linux-gnu, `.ci/install.d/30-arm64.sh`.)
"""
import argparse
import json
import os
import re
import subprocess
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TARGET = "aarch64-unknown-linux-gnu"
# qemu's CPU model per path: NeonDot needs dotprod (max has it); the others run on either
CPU = {"portable": "max", "neon": "cortex-a72", "neon-dot": "max"}
IN_ADDR = re.compile(r"^0x([0-9a-f]+):\s")
TRACE = re.compile(r"^Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/")


def count(exe, model, scenes, reps, path, log):
    env = dict(os.environ, QEMU_CPU=CPU[path])
    cmd = ["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu", "-d", "in_asm,exec,nochain", "-D", log, exe, model, scenes, str(reps), path]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    row = json.loads(out.splitlines()[0])
    sizes, executed, block, pc0 = {}, [], 0, None
    with open(log, errors="replace") as f:
        for line in f:
            if line.startswith("IN:"):
                if pc0 is not None:
                    sizes[pc0] = block
                pc0, block = None, 0
            elif m := IN_ADDR.match(line):
                if pc0 is None:
                    pc0 = int(m.group(1), 16)
                block += 1
            elif m := TRACE.match(line):
                executed.append(int(m.group(1), 16))
    if pc0 is not None:
        sizes[pc0] = block
    missing = sum(1 for pc in executed if pc not in sizes)
    assert missing == 0, f"{missing} executed blocks without a translation in the log"
    return sum(sizes[pc] for pc in executed), row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=os.path.join(ROOT, "models", "m4-all.tjq8"))
    ap.add_argument("--golden", default=os.path.join(ROOT, "models", "m4-all.golden.json"))
    ap.add_argument("--scene", type=int, default=1, help="index of the golden file's scene (1: 3 agents)")
    ap.add_argument("--extra", type=int, default=2, help="N: extra predictions in the second run")
    ap.add_argument("--paths", default="portable,neon,neon-dot")
    args = ap.parse_args()
    target_dir = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    exe = os.path.join(target_dir, TARGET, "release", "examples", "bench_scene")
    golden = json.load(open(args.golden))
    scene = golden["scenes"][args.scene]
    with tempfile.TemporaryDirectory() as tmp:
        scenes = os.path.join(tmp, "scene.json")
        json.dump([{"obs": scene["obs"], "wind": scene["wind"]}], open(scenes, "w"))
        for path in args.paths.split(","):
            log = os.path.join(tmp, "qemu.log")
            base, row = count(exe, args.model, scenes, 1, path, log)
            more, _ = count(exe, args.model, scenes, 1 + args.extra, path, log)
            per = (more - base) / args.extra
            print(
                f"{row['path']}: {row['agents']} agents x {row['samples']} samples, {row['macs']:,} MACs, "
                f"{per:,.0f} instructions per prediction, {per / row['macs']:.3f} instructions/MAC "
                f"(qemu -cpu {CPU[path]})"
            )


if __name__ == "__main__":
    main()
