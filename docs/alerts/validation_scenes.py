"""The scene files the default model held out for validation: `fit`'s split of 7days1-4
train (--val-fraction 0.15, validation seed 0) is by whole scene files, so m4-all (stride 4;
its log says 60,253 train and 2,086 validation windows, which this reproduces) and edge-a
(stride 1, `--val-seed 0`: 240,399 train windows) held out the same 76 files. Printed relative to the
TrajAir data directory, one per line, alternately marked `fit` and `check`: the alert
calibration is fitted on the first half and checked on the second (README, "Calibration").

    cd train && PYTHONPATH=. .venv/bin/python ../docs/alerts/validation_scenes.py ../../shared/data/trajair
"""
import os
import sys

from trajair_train.data import load_windows, train_val_split

data = sys.argv[1]
windows = load_windows([os.path.join(data, f"7days{i}", "train") for i in (1, 2, 3, 4)], stride=4, progress=False)
train, val = train_val_split(windows, 0.15, 0)
assert (len(train), (len(val) + 3) // 4) == (60253, 2086), "not m4-all's split"
for i, scene in enumerate(sorted(set(val.scene))):
    print("fit" if i % 2 == 0 else "check", os.path.relpath(scene, data))
