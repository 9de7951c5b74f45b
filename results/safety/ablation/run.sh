#!/bin/bash
# Runs cells of the force-limit issue's modality ablation, `vt-ablation --preset safety`, one at a time
# (a job a core: `taskset -c CORE results/safety/ablation/run.sh ROW-seedS ...`; ROW oracle is row state).
# MAX_MINUTES=M ends each cell's training stage after M minutes (between DAgger rounds, saved; the same
# command again continues it).
set -euo pipefail
for job; do
    row=${job%-seed*}
    .venv/bin/vt-ablation --preset safety --modalities "${row/oracle/state}" --seeds "${job##*-seed}" \
        ${MAX_MINUTES:+--max-minutes "$MAX_MINUTES"}
done
