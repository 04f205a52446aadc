#!/usr/bin/env bash
# ThreadSanitizer over the code that runs on more than one thread: the
# Tracker's asynchronous search (tests/search_policy_test, AsyncSearch.*)
# and the aamtrack element's search tests (tests/gst/gst_search_test: the
# handover, flushes, segments and state changes to READY and NULL while a
# search runs), in a build directory of its own. GLib and GStreamer are not instrumented: their locks are invisible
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
tests=(tests/search_policy_test tests/gst/gst_search_test)
ninja -C "$dir" "${tests[@]}" gst/libgstaam.so
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1"
# The instrumented plugin loads only into an instrumented process: no
# gst-plugin-scanner (it is not), the registry is built in the test itself.
export GST_REGISTRY_FORK=no
# Only our plugin: the system's (OpenCV's pulls in libOpenNI2, whose own
# locking TSan reports) are not needed by these tests.
export GST_PLUGIN_SYSTEM_PATH_1_0=""
# (A registry written by a forked scanner lists the plugin as unloadable.)
rm -f "$dir/tests/gst/registry.bin"
# The tests that run more than one thread (the budget's and the offline
# ones are single-threaded and slow under TSan).
meson test -C "$dir" --no-rebuild --print-errorlogs --timeout-multiplier 6 search_policy_test \
  --test-args=--gtest_filter='AsyncSearch.*'
meson test -C "$dir" --no-rebuild --print-errorlogs --timeout-multiplier 6 gst_search_test \
  --test-args=--gtest_filter='Search.*'
