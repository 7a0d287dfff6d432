#!/usr/bin/env bash
# Evidence of evolution: 4 independent runs of a mid-size experiment (Table 1 operators,
# population 40, at most 12 generations, full 20 s trials in the corridor, on PyBullet, the
# engine they were made on) on 2 workers, then
# the plot of best fitness per generation. About 10-12 minutes on 2 free cores, much longer
# when other work shares them.
# Usage: scripts/evolution_evidence.sh [OUT_DIR]   (default results/evolution/mid)
# Re-running with an existing OUT_DIR continues it (--resume) instead of overwriting it.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-python3}"
OUT="${1:-results/evolution/mid}"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
RESUME=()
if [[ -f "$OUT/experiment.json" ]]; then RESUME=(--resume); fi
"$PY" -m snakebot_ros.cli.evolver --preset paper --runs 4 --seed 0 --population 40 \
    --generations 12 --workers 2 --engine pybullet --out "$OUT" "${RESUME[@]}"
"$PY" -m snakebot_ros.evolution.plot "$OUT" "$OUT/best_fitness.png"
echo "plot: $OUT/best_fitness.png"
