#!/usr/bin/env bash
# Python environment of train/ (the only Python in the project): train/.venv with the pinned
# requirements. PyPI's torch wheel for Linux is the CUDA build and pulls ~25 nvidia wheels
# (about 5.4 GB installed); pip's cache on the machine makes re-installs offline and fast.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=train/.venv
lock=train/requirements.lock
stamp=$venv/.installed-lock
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && cmp -s "$lock" "$stamp"; then
    echo "train/.venv is up to date"
    exit 0
fi
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$lock"
"$venv/bin/python" -c "import torch, numpy, pytest; print('torch', torch.__version__, 'numpy', numpy.__version__)"
cp "$lock" "$stamp"
