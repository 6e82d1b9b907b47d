#!/usr/bin/env bash
# The families export test compiles exported C family files and a small driver against the
# wheel's libapriltag with the system C compiler. Idempotent: returns at once when cc exists.
set -euo pipefail
if command -v cc > /dev/null && [ -e /usr/include/stdio.h ]; then
  exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get > /dev/null; then
  echo "setup(families): apt-get install gcc libc6-dev"
  apt-get update -qq > /dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends gcc libc6-dev > /dev/null
else
  echo "setup(families): exporting C families is tested with a C compiler; as root run:" \
       "apt-get install gcc libc6-dev  (that test is skipped until then)" >&2
fi
