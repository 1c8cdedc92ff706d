#!/usr/bin/env bash
# DuckDB from PyPI for daemon/tests/archive_cli.rs (issue 13: `trajaird archive`'s Parquet
# files read by an engine that is not ours): its own small environment, tests/duckdb/.venv,
# apart from train/.venv (whose lock keys a 5.4 GB torch environment). The test fails with
# this script's name when the environment is missing.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=tests/duckdb/.venv
req=tests/duckdb/requirements.txt
stamp=$venv/.installed-requirements
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && cmp -s "$req" "$stamp"; then
    echo "tests/duckdb/.venv is up to date"
    exit 0
fi
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req"
"$venv/bin/python" -c "import duckdb; print('duckdb', duckdb.__version__)"
cp "$req" "$stamp"
