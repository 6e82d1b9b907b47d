#!/usr/bin/env bash
# The main job (make demo): the thesis-hover scenario at its small default size (42 frames of
# the 24-inch tagCustom48h12 array 0.5-5 m away in the seven wave conditions of thesis Table
# 5.2, 6 frames without a marker, 16 samples per pixel), scored, then the thesis-reproduction
# and layout-selection reports of that run. Set-up is done by make.
set -euo pipefail
cd "$(dirname "$0")/.."
DM=.venv/bin/deckmark
PY=.venv/bin/python
OUT=out/demo
mkdir -p "$OUT"
$DM bench scenarios/thesis-hover.yaml -o "$OUT" "$@"
reports=()
if $PY -c "import deckmark.reports.cli" 2>/dev/null; then
  for kind in thesis layout; do
    if $DM report "$kind" "$OUT" -o "$OUT/report-$kind.html"; then
      reports+=("$OUT/report-$kind.html")
    else
      echo "demo: 'deckmark report $kind' failed; the bench results are in $OUT" >&2
    fi
  done
else
  echo "demo: 'deckmark report' is not available yet; the bench results are in $OUT"
fi
echo
echo "bench results: $OUT/results.parquet, $OUT/summary.csv (run: $OUT/run.json)"
for r in "${reports[@]}"; do
  echo "report: $r"
done
