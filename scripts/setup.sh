#!/usr/bin/env bash
# Create (or update) .venv with tactilekit, its dependencies and the dev tools.
# torch is pinned to exactly 2.13.0: a CPU build is served for it, while any looser
# spec (pytorch-kinematics asks for torch>=2.1) pulls a CUDA build of several GB.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -c constraints.txt "torch==2.13.0"
.venv/bin/python -m pip install -q -c constraints.txt -e ".[dev]"
