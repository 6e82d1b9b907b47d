#!/usr/bin/env bash
# Debian's chromium, used headless by tests/test_reports_screenshot.py to screenshot each
# report and check that it is not blank. Idempotent: does nothing when chromium is there.
set -euo pipefail
if command -v chromium >/dev/null 2>&1; then
  exit 0
fi
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "setup: installing chromium (report screenshots)"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core >/dev/null
else
  echo "setup: report screenshots need Debian's chromium; install it with: apt-get install chromium" >&2
fi
