#!/usr/bin/env bash
# Apache Spark (PySpark from PyPI, with its jars) for daemon/tests/archive_cli.rs (issue 13:
# `trajaird archive`'s Parquet files read by engines that are not ours, Spark beside
# DuckDB): its own environment, tests/spark/.venv (about 520 MB), and a Java runtime (Spark
# 4 needs 17 or newer) from Debian when none is on the PATH. The test fails with this
# script's name when either is missing.
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! command -v java >/dev/null 2>&1; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq openjdk-17-jre-headless >/dev/null
fi
java -version 2>&1 | head -1
. .ci/venv.sh
venv_from_requirements tests/spark/.venv tests/spark/requirements.txt "import pyspark; print('pyspark', pyspark.__version__)"
