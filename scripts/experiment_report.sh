#!/usr/bin/env bash
# The derived results of a full-scale evolution experiment, made again from its run folders:
# the results table against the CMA-ES baselines (table.md), the diagnostics of every finished
# run (diagnostics.md), the sensor ablation in each run's own worlds (ablation.md), and the
# analysis: convergence figure (the paper's Fig. 5) and strategy table (analysis/).
# A run counts once it has finished (its robust.json is written at its end).
# Usage: scripts/experiment_report.sh EXPERIMENT_DIR [BASELINE_DIR...]
#   e.g. scripts/experiment_report.sh results/evolution/improved \
#            results/baselines/corridor_rate60_model4_4000 results/baselines/corridor_7844
# A few minutes on 2 cores (two trials per run for the diagnostics, 16 for the ablation).
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
if [[ $# -lt 1 || ! -d "$1" ]]; then
    echo "experiment_report: error: give an experiment folder (and baseline folders)" >&2
    exit 2
fi
OUT="$1"; shift
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
BASELINES=()
for b in "$@"; do BASELINES+=(--baseline "$b"); done
"$PY" scripts/experiment_table.py "$OUT" "${BASELINES[@]}" > "$OUT/table.md"
FINISHED=()
for d in "$OUT"/run_*; do [[ -f "$d/robust.json" ]] && FINISHED+=("$d"); done
if [[ ${#FINISHED[@]} -gt 0 ]]; then
    "$PY" scripts/diagnose_run.py "${FINISHED[@]}" --table "$OUT" > /dev/null
    "$PY" scripts/ablation.py "${FINISHED[@]}" --table "$OUT" --workers 2 > /dev/null
fi
"$PY" -m snakebot_ros.cli.analyze "$OUT" --out "$OUT/analysis" --no-render > /dev/null
echo "report: $OUT/table.md $OUT/diagnostics.md $OUT/ablation.md $OUT/analysis/report.md"
