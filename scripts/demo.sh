#!/usr/bin/env bash
# The main job on its built-in default scenario (make demo; set-up is done by make):
#   1. the families the thesis uses: tagCustom24h13 generated, Table 3.1's theory;
#   2. the thesis configuration's emulated JeVois A33 cost against its 48 Hz;
#   3. the thesis-hover scenario at its small default size (the 24-inch tagCustom48h12 array
#      0.5-5 m away in the wave conditions of thesis Table 5.2, plus frames without a marker),
#      rendered, detected and scored;
#   4. three layouts of the same printed size compared over the thesis's 1-5 m (layout-compare);
#   5. the thesis-reproduction report of the hover run and the layout-selection report of the comparison.
set -euo pipefail
cd "$(dirname "$0")/.."
DM=.venv/bin/deckmark
OUT=out/demo
mkdir -p "$OUT"

echo "== families"
$DM families generate --layout custom_ddddddddbbbbbddbwwwbddbwxwbddbwwwbddbbbbbdddddddd \
    --min-hamming 13 --seed-convention public -o "$OUT/tagCustom24h13.json"
$DM families theory tagCustom48h12 --no-measure
$DM families theory "$OUT/tagCustom24h13.json" --no-measure

echo "== emulated JeVois A33 cost of the thesis configuration"
$DM armcost thesis || echo "demo: the ARM cost model is not available here (see the message above)"

echo "== bench: thesis-hover"
$DM bench scenarios/thesis-hover.yaml -o "$OUT" "$@"

echo "== bench: layout-compare (three layouts of 24-inch outer size)"
$DM bench scenarios/layout-compare.yaml -o "$OUT/layouts" "$@"

echo "== reports"
$DM report thesis "$OUT" -o "$OUT/report-thesis.html"
$DM report layout "$OUT/layouts" -o "$OUT/report-layout.html"
echo
echo "bench results: $OUT/results.parquet, $OUT/frames.parquet, $OUT/poses.parquet, $OUT/summary.csv"
echo "layout comparison: $OUT/layouts/results.parquet"
for kind in thesis layout; do
  echo "report: $OUT/report-$kind.html"
done
