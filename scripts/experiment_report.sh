#!/usr/bin/env bash
# The derived results of a full-scale evolution experiment, made again from its run folders:
# the results table against CMA-ES baselines (table.md, and in the experiment's README.md
# between its <!-- table --> lines), the diagnostics of every finished run
# (diagnostics.md) and the sensor ablation in each finished run's own worlds (ablation.md);
# a run has finished once its robust.json is written. Then the analysis of every run folder,
# finished or under way: the convergence figure (the paper's Fig. 5) and the strategy table
# (analysis/).
# Usage: scripts/experiment_report.sh EXPERIMENT_DIR [BASELINE_DIR...]
#   e.g. scripts/experiment_report.sh results/evolution/improved \
#            results/baselines/corridor_rate60_model4_1000 results/baselines/corridor_2500
# A few minutes on 2 cores (two trials per run for the diagnostics, 16 for the ablation).
set -euo pipefail
if [[ $# -lt 1 || ! -d "$1" ]]; then
    echo "experiment_report: error: ${1:-(none)}: give an experiment folder (and baseline" \
         "folders)" >&2
    exit 2
fi
REPO="$(cd "$(dirname "$0")/.." && pwd)"
# Paths relative to the checkout, so that the committed tables name them as a clone has them.
OUT="$(realpath --relative-to="$REPO" "$1")"; shift
BASELINES=()
for b in "$@"; do
    if [[ ! -f "$b/summary.json" ]]; then
        echo "experiment_report: error: $b: not a baseline folder (no summary.json)" >&2
        exit 2
    fi
    BASELINES+=(--baseline "$(realpath --relative-to="$REPO" "$b")")
done
cd "$REPO"
PY="${PYTHON:-.venv/bin/python}"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
# The table is written whole or not at all; so is the experiment README's copy of it, when the
# README has <!-- table --> ... <!-- /table --> lines.
README=()
if [[ -f "$OUT/README.md" ]] && grep -qx '<!-- table -->' "$OUT/README.md"; then
    README=(--readme "$OUT/README.md")
fi
"$PY" scripts/experiment_table.py "$OUT" "${BASELINES[@]}" "${README[@]}" > "$OUT/.table.md.tmp"
mv "$OUT/.table.md.tmp" "$OUT/table.md"
FINISHED=()
for d in "$OUT"/run_*; do [[ -f "$d/robust.json" ]] && FINISHED+=("$d"); done
if [[ ${#FINISHED[@]} -gt 0 ]]; then
    "$PY" scripts/diagnose_run.py "${FINISHED[@]}" --table "$OUT" > /dev/null
    "$PY" scripts/ablation.py "${FINISHED[@]}" --table "$OUT" --workers 2 > /dev/null
fi
"$PY" -m snakebot_ros.cli.analyze "$OUT" --out "$OUT/analysis" --no-render > /dev/null
echo "report: $OUT/table.md $OUT/diagnostics.md $OUT/ablation.md $OUT/analysis/report.md"
