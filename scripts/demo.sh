#!/usr/bin/env bash
# The main job on its built-in default scenario.
set -euo pipefail
cd "$(dirname "$0")/.."
DM=.venv/bin/deckmark
mkdir -p out/demo
$DM families list
$DM families generate --layout custom_ddddddddbbbbbddbwwwbddbwxwbddbwwwbddbbbbbdddddddd \
    --min-hamming 13 --seed-convention public -o out/demo/tagCustom24h13.json
for fam in tagCustom48h12 out/demo/tagCustom24h13.json "tagCustom48h12[0-3]"; do $DM families theory "$fam"; done
