#!/usr/bin/env bash
# The core test suite under AddressSanitizer + UndefinedBehaviorSanitizer
# (a second build directory), then each libFuzzer target for a bounded time.
#   tools/run-sanitizers.sh [fuzz-seconds-per-target]   (default 20)
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup-deps.sh
seconds=${1:-20}
dir=build-asan
# UBSan's checks of pointers (null, alignment, object-size, vptr,
# pointer-overflow, nonnull attributes) double GCC's compile time on the
# Eigen-heavy sources (model_builder.cc: 38 s with them, 20 s without, on the
# 2-core VM). They are left out here: ASan itself stops on a null or
# out-of-bounds access, and the fuzzers (clang, tools/run-fuzzers.sh) run
# every UBSan check. The arithmetic checks (signed overflow, shifts, bounds,
# division by zero, enum and bool values) stay, and float-cast-overflow
# (not in GCC's -fsanitize=undefined) is added.
no_ubsan=-fno-sanitize=null,alignment,object-size,vptr,pointer-overflow,nonnull-attribute,returns-nonnull-attribute
if [ ! -f "$dir/build.ninja" ]; then
  # -O1 without debug info keeps the instrumented build affordable on 2 cores.
  meson setup "$dir" --buildtype=plain -Doptimization=1 -Db_sanitize=address,undefined -Db_lundef=false \
    -Dc_args="$no_ubsan -fsanitize=float-cast-overflow" -Dcpp_args="$no_ubsan -fsanitize=float-cast-overflow" \
    -Dgstreamer=disabled -Dbenchmarks=disabled >/dev/null
else  # a directory set up before these flags gets them too
  meson configure "$dir" -Dc_args="$no_ubsan -fsanitize=float-cast-overflow" \
    -Dcpp_args="$no_ubsan -fsanitize=float-cast-overflow" >/dev/null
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
# occlusion_test's multi-seed tests (FortyPercentHiddenOnHeldOutSeeds,
# HeldOutSeedsKeepTheThirtyPercentTracks, ClutterOverAFifthIsFlaggedOnHeldOutSeeds,
# the only tests named *HeldOut*) run the code of its seed-1 tests on more
# sequences, and took 3 of its 4 minutes here: they run in the release
# suite only.
GTEST_FILTER='-*HeldOut*' meson test -C "$dir" --suite core --no-rebuild --print-errorlogs --num-processes 2 \
  --timeout-multiplier 4
bash tools/run-fuzzers.sh "$seconds"
