#!/usr/bin/env bash
# Creates .venv with everything vt_drake needs, from scratch. Safe to rerun.
set -euo pipefail
cd "$(dirname "$0")"
python3 -m venv .venv
# The local CPU wheel first: anything that pulls plain "torch" would fetch a multi-GB CUDA build.
.venv/bin/pip install -q torch==2.13.0
.venv/bin/pip install -q -e ".[dev]"
# Debian's packages, as root (CI and these machines): Graphviz's dot draws the diagram (vt-sim --diagram);
# Chromium, driven headless by playwright, is the browser the replay pages are tested in.
missing=""
command -v dot > /dev/null || missing="$missing graphviz"
command -v chromium > /dev/null || missing="$missing chromium"
if [ -n "$missing" ]; then
    if [ "$(id -u)" = 0 ]; then
        (apt-get install -y -q $missing || (apt-get update -q && apt-get install -y -q $missing)) > /dev/null
    else
        echo "setup.sh: missing Debian packages:$missing (sudo apt-get install$missing)" >&2
    fi
fi
