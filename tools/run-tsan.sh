#!/usr/bin/env bash
# ThreadSanitizer over the code that runs on more than one thread: the
# Tracker's asynchronous search (tests/search_policy_test) and the aamtrack
# element's tests (tests/gst: the search policy, flushes and state changes
# while a search runs, the element itself), in a build directory of its
# own. GLib and GStreamer are not instrumented: their locks are invisible
# to TSan, but none of our data crosses threads through them in these
# tests (GstHarness pushes on the test's thread; the search thread is ours
# and synchronises with std::mutex).
#   tools/run-tsan.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup-deps.sh
dir=build-tsan
if [ ! -f "$dir/build.ninja" ]; then
  meson setup "$dir" --buildtype=plain -Doptimization=1 -Db_sanitize=thread -Db_lundef=false \
    -Dbenchmarks=disabled -Dintrospection=disabled >/dev/null
fi
tests=(tests/search_policy_test tests/gst/gst_search_test tests/gst/gst_aamtrack_test)
ninja -C "$dir" "${tests[@]}" gst/libgstaam.so
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1"
meson test -C "$dir" --no-rebuild --print-errorlogs --num-processes 1 --timeout-multiplier 6 \
  search_policy_test gst_search_test gst_aamtrack_test
