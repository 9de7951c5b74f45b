#!/usr/bin/env bash
# Creates .venv with everything vt_drake needs, from scratch. Safe to rerun.
set -euo pipefail
cd "$(dirname "$0")"
python3 -m venv .venv
# The local CPU wheel first: anything that pulls plain "torch" would fetch a multi-GB CUDA build.
.venv/bin/pip install -q torch==2.13.0
.venv/bin/pip install -q -e ".[dev]"
# Graphviz's dot draws the diagram (vt-sim --diagram); Debian's package, as root (CI and these machines).
if ! command -v dot > /dev/null; then
    if [ "$(id -u)" = 0 ]; then
        (apt-get install -y -q graphviz || (apt-get update -q && apt-get install -y -q graphviz)) > /dev/null
    else
        echo "setup.sh: graphviz's dot is missing (vt-sim --diagram needs it): sudo apt-get install graphviz" >&2
    fi
fi
