#!/usr/bin/env bash
# The main job on the embedded default input: installs what is missing, builds, and runs
# `facecast demo` (procedural talking head -> archive -> decoder -> meshes, sheet, report).
#   scripts/demo.sh [OUT_DIR]    (default: demo-out)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-demo-out}
bash "$root/scripts/build.sh" "$root/build" -DBUILD_TESTING=OFF >&2
exec "$root/build/tools/facecast" demo --out "$out"
