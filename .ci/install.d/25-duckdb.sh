#!/usr/bin/env bash
# DuckDB from PyPI for daemon/tests/archive_cli.rs (issue 13: `trajaird archive`'s Parquet
# files read by an engine that is not ours): its own small environment, tests/duckdb/.venv,
# apart from train/.venv (whose lock keys a 5.4 GB torch environment). The test fails with
# this script's name when the environment is missing.
set -euo pipefail
cd "$(dirname "$0")/../.."
. .ci/venv.sh
venv_from_requirements tests/duckdb/.venv tests/duckdb/requirements.txt "import duckdb; print('duckdb', duckdb.__version__)"
