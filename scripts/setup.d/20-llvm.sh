#!/usr/bin/env bash
# LLVM >= 18 for Dr.Jit's LLVM backend (Mitsuba's llvm_ad_* variants).
#
# Debian 12's default LLVM 15 aborts Dr.Jit at its first kernel ("Cannot select: fminimum"),
# so we unpack Debian's libllvm19 package into the ignored folder .cache/llvm/ (no system
# change, works without root). deckmark.render.variant finds it there by itself. Without it,
# deckmark falls back to the slower scalar_* variants with a one-line warning.
set -euo pipefail
cd "$(dirname "$0")/../.."

dest=.cache/llvm
if compgen -G "$dest/usr/lib/*/libLLVM*.so*" > /dev/null; then
  exit 0   # already there
fi
for lib in /usr/lib/*/libLLVM-1[89].so* /usr/lib/*/libLLVM-2[0-9].so* /usr/lib/*/libLLVM.so.1[89]* /usr/lib/*/libLLVM.so.2[0-9]*; do
  if [ -e "$lib" ]; then
    exit 0   # a system LLVM >= 18 is installed; variant.py looks there too
  fi
done
if ! command -v apt-get > /dev/null; then
  echo "setup(llvm): no apt-get here; install LLVM >= 18 (libLLVM.so) and set DRJIT_LIBLLVM_PATH to it," \
       "or deckmark renders with the slower scalar variant" >&2
  exit 0
fi
echo "setup(llvm): fetching Debian's libllvm19 into $dest"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fetch() { (cd "$tmp" && apt-get download "$1" > /dev/null 2>&1); }
if ! fetch libllvm19; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq > /dev/null
  fi
  if ! fetch libllvm19; then
    echo "setup(llvm): could not download libllvm19 (run 'apt-get update' as root, or install LLVM >= 18);" \
         "deckmark will render with the slower scalar variant" >&2
    exit 0
  fi
fi
mkdir -p "$dest.tmp"
for deb in "$tmp"/*.deb; do
  dpkg-deb -x "$deb" "$dest.tmp"
done
rm -rf "$dest"
mv "$dest.tmp" "$dest"
lib=$(ls "$dest"/usr/lib/*/libLLVM.so.* | head -1)
# libLLVM's own dependencies (libz3, libedit, libxml2, ...) must come from the system.
missing=$(ldd "$lib" | awk '/not found/ {print $1}' | tr '\n' ' ')
if [ -n "$missing" ]; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq > /dev/null
    apt-get install -y -qq --no-install-recommends libz3-4 libedit2 libxml2 libffi8 libzstd1 zlib1g > /dev/null
  else
    echo "setup(llvm): $lib needs $missing; install them (apt-get install libz3-4 libedit2 libxml2)" >&2
  fi
fi
echo "setup(llvm): $lib"
