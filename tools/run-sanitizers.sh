#!/usr/bin/env bash
# The core test suite under AddressSanitizer + UndefinedBehaviorSanitizer
# (a second build directory), then each libFuzzer target for a bounded time.
#   tools/run-sanitizers.sh [fuzz-seconds-per-target]   (default 20)
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup-deps.sh
seconds=${1:-20}
dir=build-asan
if [ ! -f "$dir/build.ninja" ]; then
  # -O1 without debug info keeps the instrumented build affordable on 2 cores.
  meson setup "$dir" --buildtype=plain -Doptimization=1 -Db_sanitize=address,undefined -Db_lundef=false \
    -Dgstreamer=disabled -Dbenchmarks=disabled >/dev/null
fi
# The core tests run under the sanitizers, with the tools tools_test and
# annotate_headless_test run.
targets=(tools/aam-synth tools/aam-build tools/aam-fit tools/aam-score tools/aam-modes tools/aam-info
  tools/annotate/aam-annotate-headless)
for f in tests/*_test.cc; do
  name=$(basename "$f" .cc)
  case "$name" in imm_test|talking_face_test) continue ;; esac
  targets+=("tests/$name")
done
ninja -C "$dir" "${targets[@]}"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
meson test -C "$dir" --suite core --no-rebuild --print-errorlogs --num-processes 2 --timeout-multiplier 4
bash tools/run-fuzzers.sh "$seconds"
