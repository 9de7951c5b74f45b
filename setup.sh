#!/usr/bin/env bash
# Creates .venv with everything vt_drake needs, from scratch. Safe to rerun.
set -euo pipefail
cd "$(dirname "$0")"
python3 -m venv .venv
# The local CPU wheel first: anything that pulls plain "torch" would fetch a multi-GB CUDA build.
.venv/bin/pip install -q torch==2.13.0
.venv/bin/pip install -q -e ".[dev]"
