#!/usr/bin/env bash
# Python environment of train/ (the only Python in the project): train/.venv with the pinned
# requirements. PyPI's torch wheel for Linux is the CUDA build and pulls ~25 nvidia wheels
# (about 5.4 GB installed, minutes to unpack even from pip's cache). So a clone without its
# own train/.venv links it to a machine-wide one keyed by the lock file's hash
# (~/.cache/trajair-edge/venv-<hash>, or TRAJAIR_VENV_CACHE), built once per machine and lock
# and reused by every later clone, as pip's and cargo's caches are. A real train/.venv
# directory (a developer's) is used and updated in place.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=train/.venv
lock=train/requirements.lock
if [ ! -e "$venv" ] || [ -L "$venv" ]; then
    cache=${TRAJAIR_VENV_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/trajair-edge}
    env_dir=$cache/venv-$(sha256sum "$lock" | cut -c1-16)
    mkdir -p "$cache"
    ln -sfn "$env_dir" "$venv"
    # two clones installing at once wait for each other
    exec 9>"$cache/install.lock"
    flock 9
else
    env_dir=$venv
fi
stamp=$env_dir/.installed-lock
if [ -x "$env_dir/bin/python" ] && [ -f "$stamp" ] && cmp -s "$lock" "$stamp"; then
    echo "train/.venv is up to date ($env_dir)"
    exit 0
fi
python3 -m venv "$env_dir"
"$env_dir/bin/python" -m pip install --quiet --disable-pip-version-check -r "$lock"
"$env_dir/bin/python" -c "import torch, numpy, pytest; print('torch', torch.__version__, 'numpy', numpy.__version__)"
cp "$lock" "$stamp"
