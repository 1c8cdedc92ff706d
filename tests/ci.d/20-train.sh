#!/usr/bin/env bash
# train/: pytest (tests needing ../shared skip without it), then a short training smoke run:
# fit a tiny model for one epoch, export it to .tjq8 and evaluate float and int8 on test data.
set -euo pipefail
cd "$(dirname "$0")/../.."
py=train/.venv/bin/python
export PYTHONPATH=train
set +e
"$py" -m pytest -q -p no:cacheprovider train/tests
rc=$?
set -e
case $rc in
0) ;;
5) echo "pytest collected no tests: train/tests is missing"; exit 1 ;;
*) echo "pytest failed (exit $rc)"; exit "$rc" ;;
esac

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
data=../shared/data/trajair
if [ -d "$data/7days3/train" ]; then
    train_set=$data/7days3/train; test_set=$data/7days3/test; stride=50
else
    train_set=train/tests/data/7days1-scene-sample.txt; test_set=$train_set; stride=5
fi
"$py" -m trajair_train fit --config tiny --train "$train_set" --out "$work/run" --stride "$stride" \
    --epochs 1 --val-stride 5 2> "$work/progress.txt"
"$py" -m trajair_train export --model "$work/run/best.pt" --out "$work/tiny.tjq8" --calib "$train_set" \
    --calib-windows 300 --golden "$work/tiny.golden.json" --golden-windows 3
"$py" -m trajair_train eval --test "$test_set" --every 20 --model "$work/run/best.pt" --int8 "$work/tiny.tjq8" \
    --json "$work/eval.json" > /dev/null
"$py" - "$work/eval.json" "$work/run/best.pt" "$work/tiny.tjq8" <<'PY'
import json, sys
rows = json.load(open(sys.argv[1]))
cv, fl, q8 = rows["constant_velocity"], rows[sys.argv[2]], rows[sys.argv[3]]
print(f"smoke: windows {rows['windows']}, CV ADE {cv['paper_ade']:.3f}, float {fl['paper_ade']:.3f}, int8 {q8['paper_ade']:.3f}")
assert rows["windows"] > 0
assert abs(q8["paper_ade"] - fl["paper_ade"]) < 0.05 * fl["paper_ade"], "int8 strays from float"
PY
echo "train smoke run: 1 passed, 0 failed"
