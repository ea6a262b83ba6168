#!/usr/bin/env bash
# Installs what is missing, builds and runs every test:
#   1. a build with AddressSanitizer + UndefinedBehaviorSanitizer and warnings as errors,
#      then every CTest suite in it (unit, integration, conformance, corpus replays);
#   2. each libFuzzer target (clang) for FACECAST_FUZZ_SECONDS (default 10) from its corpus.
# FACECAST_TEST_QUICK=1 instead runs the suites once in a plain release build (faster).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
jobs=$(nproc 2>/dev/null || echo 2)
fuzz_seconds=${FACECAST_FUZZ_SECONDS:-10}

step() { printf '\n==== %s ====\n' "$*"; }

bash "$root/scripts/install-deps.sh"
step "source format (.clang-format)"
bash "$root/scripts/check-format.sh"

if [ "${FACECAST_TEST_QUICK:-0}" = 1 ]; then
  step "release build (warnings are errors) and tests"
  bash "$root/scripts/build.sh" "$root/build-test" -DBUILD_TESTING=ON -DFACECAST_WERROR=ON
  ctest --test-dir "$root/build-test" --output-on-failure -j "$jobs"
  exit 0
fi

step "ASan + UBSan build (warnings are errors) and tests"
bash "$root/scripts/build.sh" "$root/build-asan" -DBUILD_TESTING=ON -DFACECAST_WERROR=ON \
  -DFACECAST_SANITIZE=ON
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  LSAN_OPTIONS=suppressions="$root/tests/sanitizers/lsan.supp" \
  ctest --test-dir "$root/build-asan" --output-on-failure -j "$jobs"

if [ -f "$root/tests/fuzz/CMakeLists.txt" ] && [ "$fuzz_seconds" -gt 0 ]; then
  step "libFuzzer, ${fuzz_seconds}s per target"
  launcher=()
  if command -v ccache >/dev/null; then
    launcher=(-DCMAKE_C_COMPILER_LAUNCHER=ccache -DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
    export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1
  fi
  if [ ! -f "$root/build-fuzz/build.ninja" ]; then
    CC=clang CXX=clang++ cmake -S "$root" -B "$root/build-fuzz" -G Ninja "${launcher[@]}" \
      -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -gline-tables-only -DNDEBUG" \
      -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O2 -gline-tables-only -DNDEBUG" -DBUILD_TESTING=ON -DFACECAST_FUZZ=ON \
      -DFACECAST_NETWORK=OFF >/dev/null
  fi
  # Every folder tests/fuzz/corpus/NAME is the seed corpus of the target fuzz_NAME.
  targets=()
  for dir in "$root"/tests/fuzz/corpus/*/; do targets+=("fuzz_$(basename "$dir")"); done
  cmake --build "$root/build-fuzz" -j "$jobs" --target "${targets[@]}"
  for target in "${targets[@]}"; do
    corpus=$(mktemp -d)
    cp "$root/tests/fuzz/corpus/${target#fuzz_}"/* "$corpus"/
    binary=$(find "$root/build-fuzz" -name "$target" -type f -perm -u+x | head -n 1)
    "$binary" -max_total_time="$fuzz_seconds" -rss_limit_mb=2048 -timeout=10 \
      -print_final_stats=1 "$corpus"
    rm -rf "$corpus"
  done
fi
step "all tests passed"
