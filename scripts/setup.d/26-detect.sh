#!/usr/bin/env bash
# The AprilTag detector's per-frame readout (bench/detect/apriltag_frame.c), compiled once with the
# C compiler 25-families.sh installs, into the ignored folder .cache/native/. Without it the
# detector reads its detections out in Python (the same records, a few % slower a frame).
# Idempotent: a second run finds the library and returns at once.
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! .venv/bin/python -m deckmark.bench.detect.apriltag_frame > /dev/null; then
  echo "setup(detect): the compiled AprilTag readout did not build (see above); the detector uses" \
       "its Python readout until it does" >&2
fi
