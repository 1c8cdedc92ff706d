#!/usr/bin/env bash
# arm64, the build a field's Raspberry Pi runs, under qemu-user (.ci/install.d/30-arm64.sh):
# 1. trajair-core's kernel and model tests (model format v1 and v2 included) for aarch64, once on qemu's `max` CPU (has
#    dotprod: paths Portable, Neon, NeonDot) and once on `cortex-a72` (a Raspberry Pi 4, no
#    dotprod: Portable, Neon); the paths each run reports are checked, so NEON cannot
#    silently fall back; then the inference bench once in criterion's test mode;
# 2. `trajaird eval` of the arm64 build prints exactly the x86 build's JSON (the repo's
#    scene files, or 7days1 test at stride 10 when ../shared is present);
# 3. one HIL replay: the arm64 `trajaird replay --pty` into the arm64 `trajaird run`, whose
#    database must hold the capture's frames, byte for byte those the x86 pair records.
set -euo pipefail
cd "$(dirname "$0")/../.."
target=aarch64-unknown-linux-gnu
sysroot=/usr/aarch64-linux-gnu
for tool in qemu-aarch64 aarch64-linux-gnu-gcc python3; do
    command -v "$tool" >/dev/null || { echo "$tool missing: run .ci/install.d/30-arm64.sh" >&2; exit 1; }
done
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CC_aarch64_unknown_linux_gnu=aarch64-linux-gnu-gcc
export AR_aarch64_unknown_linux_gnu=aarch64-linux-gnu-ar
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L $sysroot"
tdir=${CARGO_TARGET_DIR:-target}
work=$(mktemp -d)
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    rm -rf "$work"
}
trap cleanup EXIT
SECONDS=0

echo "== arm64: kernel and model tests under qemu-aarch64"
kernel_tests=(--test kernels_gemm --test kernels_requant --test kernels_conv1d --test model_paths --test model_golden --test model_versions)
check_paths() { # log, expected "paths run" list, cpu
    local n
    n=$(grep -cF "paths run: $2" "$1" || true)
    # every test that compares paths says what it ran (9 of them)
    if [ "$n" -lt 9 ]; then
        echo "arm64 ($3): expected 9 tests to run paths $2, found $n:" >&2
        grep -F "paths run" "$1" >&2 || true
        exit 1
    fi
}
QEMU_CPU=max cargo test -q -p trajair-core --release --target "$target" "${kernel_tests[@]}" -- --nocapture \
    >"$work/max.log" 2>&1 || { cat "$work/max.log"; exit 1; }
check_paths "$work/max.log" "[Portable, Neon, NeonDot]" max
grep -E '^test result|paths compared|row kernels run' "$work/max.log"
QEMU_CPU=cortex-a72 cargo test -q -p trajair-core --release --target "$target" "${kernel_tests[@]}" -- --nocapture \
    >"$work/a72.log" 2>&1 || { cat "$work/a72.log"; exit 1; }
check_paths "$work/a72.log" "[Portable, Neon]" cortex-a72
grep -qF "path NeonDot: not run (CPU lacks dotprod)" "$work/a72.log"
grep -E '^test result|paths compared|row kernels run|NeonDot: not run' "$work/a72.log" | sort | uniq -c
# The rest of the core's tests and the bench in test mode compile some 40 more aarch64
# binaries (several minutes on two cores) for code with no arm64-specific path: CI runs the
# kernels and models above; TRAJAIR_ARM64_FULL=1 runs these too.
if [ "${TRAJAIR_ARM64_FULL:-0}" = 1 ]; then
    echo "== arm64: the rest of trajair-core's tests (qemu max)"
    QEMU_CPU=max cargo test -q -p trajair-core --release --target "$target" 2>&1 | grep -E '^test result|FAILED|panicked' | sort | uniq -c
    # (pipefail: a failing test fails the script here)
    echo "== arm64: inference bench, criterion test mode (each series once; emulated timings mean nothing)"
    QEMU_CPU=max cargo bench -q -p trajair-core --features std --bench inference --target "$target" -- --test \
        >"$work/bench.log" 2>&1 || { cat "$work/bench.log"; exit 1; }
    grep -F "paths run" "$work/bench.log"
    # 2 configurations x 3 scene sizes x 3 paths (Portable, Neon, NeonDot)
    n=$(grep -c '^Success' "$work/bench.log" || true)
    [ "$n" -eq 18 ] || { echo "arm64 bench: $n of 18 series ran" >&2; cat "$work/bench.log" >&2; exit 1; }
    echo "arm64 bench: all 18 series ran once (bit-identical across paths, checked before timing)"

else
    echo "== arm64: the rest of the core's tests and the bench's test mode skipped (TRAJAIR_ARM64_FULL=1 runs them)"
fi
echo "== arm64: cross-build trajaird (profile ci-arm64: the core at opt-level 3, the rest at 0; Cargo.toml)"
cargo build -q --release -p trajaird
cargo build -q --profile ci-arm64 -p trajaird --target "$target"
x86=("$tdir/release/trajaird")
arm=(qemu-aarch64 -L "$sysroot" "$tdir/$target/ci-arm64/trajaird")
if command -v file >/dev/null; then file "$tdir/$target/ci-arm64/trajaird"; fi

echo "== arm64: eval equals the x86 build's output"
if [ -d ../shared/data/trajair/7days1/test ]; then
    data=../shared/data/trajair/7days1/test; stride=10
else
    data=tests/captures; stride=1
fi
"${x86[@]}" eval --model models/m4-all.tjq8 --data "$data" --stride "$stride" >"$work/eval-x86.json"
"${arm[@]}" eval --model models/m4-all.tjq8 --data "$data" --stride "$stride" >"$work/eval-arm.json"
cat "$work/eval-arm.json"
if ! cmp -s "$work/eval-x86.json" "$work/eval-arm.json"; then
    echo "arm64 eval differs from x86:" >&2
    diff "$work/eval-x86.json" "$work/eval-arm.json" >&2 || true
    exit 1
fi
python3 -c 'import json,sys; r=json.load(open(sys.argv[1])); assert r["windows"] > 0, r' "$work/eval-arm.json"
echo "arm64 eval on $data (stride $stride): JSON equal to x86's byte for byte"

echo "== arm64: HIL replay (trajaird replay --pty -> trajaird run)"
capture=tests/captures/7days1-test-139.beast
want=$(python3 -c 'import json,sys; c=json.load(open(sys.argv[1]))["counts"]; print(c["generated"] - c["dropped"])' "$capture.json")
hil() { # name, trajaird command...
    local name=$1 dir=$work/$1
    shift
    mkdir -p "$dir"
    "$@" replay --capture "$capture" --pty "$dir/dongle" --speed 0 >"$dir/replay.log" 2>&1 &
    local replay=$!
    pids+=("$replay")
    for _ in $(seq 100); do [ -e "$dir/dongle" ] && break; sleep 0.1; done
    "$@" run --device "$dir/dongle" --db "$dir/db.sqlite" --status-file "$dir/status.json" \
        --no-window --no-clock-sync-wait --no-metar --http "" --beast-out "" --batch-ms 200 \
        >"$dir/run.log" 2>&1 &
    local daemon=$!
    pids+=("$daemon")
    local committed=0
    for _ in $(seq 1200); do
        committed=$(python3 -c 'import json,sys
try: print(json.load(open(sys.argv[1]))["store"]["frames_committed"])
except Exception: print(0)' "$dir/status.json")
        [ "$committed" -ge "$want" ] && break
        sleep 0.1
    done
    kill -TERM "$daemon"
    wait "$daemon" || { echo "$name: trajaird run exited non-zero" >&2; cat "$dir/run.log" >&2; exit 1; }
    wait "$replay" || { echo "$name: trajaird replay failed" >&2; cat "$dir/replay.log" >&2; exit 1; }
    python3 - "$dir/db.sqlite" >"$dir/frames.txt" <<'PY'
import hashlib, sqlite3, sys
con = sqlite3.connect(f"file:{sys.argv[1]}?mode=ro", uri=True)
h, n = hashlib.sha256(), 0
for kind, data in con.execute("SELECT kind, bytes FROM raw_frames ORDER BY id"):
    h.update(str(kind).encode() + b":" + bytes(data) + b"\n")
    n += 1
print(n, h.hexdigest())
PY
    echo "$name: $(cat "$dir/frames.txt") (frames, sha256 of kind:bytes)"
}
hil x86 "${x86[@]}"
hil arm64 "${arm[@]}"
read -r n_arm _ <"$work/arm64/frames.txt"
[ "$n_arm" -eq "$want" ] || { echo "arm64 HIL: $n_arm frames recorded, the capture has $want" >&2; exit 1; }
cmp -s "$work/x86/frames.txt" "$work/arm64/frames.txt" || { echo "arm64 HIL: frames differ from the x86 run's" >&2; exit 1; }
echo "arm64 HIL: all $want frames of $capture recorded, equal to the x86 run's"
echo "arm64 under qemu: $SECONDS s"
echo "arm64: 3 passed, 0 failed"
