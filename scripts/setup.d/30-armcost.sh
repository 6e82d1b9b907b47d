#!/usr/bin/env bash
# The emulated ARM cost model (deckmark armcost): Debian's qemu-user and the armhf
# cross-compiler, then AprilTag C 3.4.5 (from its PyPI source distribution) built for
# Cortex-A7 with our driver and QEMU plugin into the ignored folder .cache/armcost/.
# Idempotent: a second run finds the build and returns at once.
set -euo pipefail
cd "$(dirname "$0")/../.."

need=()
command -v qemu-arm > /dev/null || need+=(qemu-user)
command -v arm-linux-gnueabihf-gcc > /dev/null || need+=(gcc-arm-linux-gnueabihf)
command -v gcc > /dev/null || need+=(gcc)
# gcc-arm-linux-gnueabihf only recommends the armhf C library; the static driver needs it.
[ -e /usr/arm-linux-gnueabihf/lib/libc.a ] || need+=(libc6-dev-armhf-cross)
# valgrind is optional: it only cross-checks the counts (x86 callgrind against ARM).
optional=()
command -v valgrind > /dev/null || optional+=(valgrind)
if [ $(( ${#need[@]} + ${#optional[@]} )) -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get > /dev/null; then
    echo "setup(armcost): apt-get install ${need[*]} ${optional[*]}"
    if ! { apt-get update -qq > /dev/null &&
           DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
             "${need[@]}" "${optional[@]}" > /dev/null; }; then
      echo "setup(armcost): apt-get install ${need[*]} ${optional[*]} failed; deckmark armcost needs them" >&2
      exit 0
    fi
  elif [ ${#need[@]} -gt 0 ]; then
    echo "setup(armcost): the ARM cost model needs Debian's ${need[*]}; as root run:" \
         "apt-get install ${need[*]}  (deckmark armcost and its tests are skipped until then)" >&2
    exit 0
  fi
fi
# The build step reuses .cache/armcost/build-<hash>/ when its inputs are unchanged.
if ! .venv/bin/python -m deckmark armcost build; then
  echo "setup(armcost): building the ARM detector failed (see above); deckmark armcost will retry" >&2
fi
