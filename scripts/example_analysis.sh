#!/usr/bin/env bash
# The committed example under results/example: what `analyze` makes of an evolution experiment
# and of the best genome it produced, also recorded as a rosbag2 MCAP bag and analysed from it.
# Usage: scripts/example_analysis.sh [EXPERIMENT_DIR] [OUT_DIR]
#        (defaults: results/evolution/mid, results/example; OUT_DIR is replaced)
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="${BIN:-.venv/bin}"
EXP="${1:-results/evolution/mid}"
OUT="${2:-results/example}"
# The run whose best fitness is highest, from the experiment's summary.
BEST_RUN=$(python3 -c 'import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print(max(rows, key=lambda r: float(r["best"]))["run"])' "$EXP/summary.csv")
BEST="$EXP/run_$(printf '%02d' "$BEST_RUN")/best.json"
BAG=$(mktemp -d)/best_bag
rm -rf "$OUT"
"$BIN/analyze" "$EXP" --out "$OUT"
"$BIN/evaluate" --genome "$BEST" --record "$BAG"
"$BIN/analyze" "$BAG" --out "$OUT/bag" --no-render
rm -rf "$(dirname "$BAG")"
echo "best genome: $BEST"
echo "report: $OUT/report.md"
