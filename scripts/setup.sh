#!/usr/bin/env bash
# Sets up everything deckmark needs, from scratch on a fresh machine, quickly when done before:
#   1. .venv with the project installed editable, with its test extras;
#   2. each area's system pieces (scripts/setup.d/*.sh: LLVM for Mitsuba's JIT, the ARM
#      cross-compiler and qemu for the cost model, chromium for report screenshots, ...).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  "$PYTHON" -m venv .venv
fi
stamp=.venv/.deckmark-installed
want=$(sha256sum pyproject.toml | cut -c1-16)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing deckmark and its dependencies into .venv"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e ".[test]"
  echo "$want" > "$stamp"
fi
for part in scripts/setup.d/*.sh; do
  [ -e "$part" ] || continue
  bash "$part"
done
