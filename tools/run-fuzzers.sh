#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan + UBSan) in build-fuzz and runs
# each for the given number of seconds (default 60), starting from the seed
# corpus in tests/fuzz/corpus/ (fuzz_model_fields writes its own seed, a
# small valid model, at run time). Prints executions and coverage per target;
# exits non-zero when any target crashes, leaks or times out (the input is
# kept as build-fuzz/<target>-crash-* etc.).
# AAM_FUZZ_SEED=N fixes libFuzzer's random seed, so that a run repeats the
# same inputs in the same order (CI does: a finding there is then one any
# longer local run with that seed meets first); unset, each run explores
# afresh.
#   tools/run-fuzzers.sh [seconds]
set -euo pipefail
seconds=${1:-60}
root=$(cd "$(dirname "$0")/.." && pwd)
build=${AAM_FUZZ_BUILD_DIR:-$root/build-fuzz}

if [ ! -f "$build/build.ninja" ]; then
  CC=clang CXX=clang++ meson setup "$build" "$root" -Dfuzzers=true \
    -Dgstreamer=disabled -Dtests=disabled -Dbenchmarks=disabled >/dev/null
fi
# Quiet unless the build fails: then its output says why.
if ! ninja -C "$build" -j2 tests/fuzz/fuzz_asf tests/fuzz/fuzz_pts tests/fuzz/fuzz_model tests/fuzz/fuzz_model_fields \
    >"$build/build.log" 2>&1; then
  tail -n 40 "$build/build.log"
  echo "run-fuzzers: the fuzz targets did not build (full log: $build/build.log)" >&2
  exit 1
fi

# Annotations are small text files; the seed models are about 8 KB.
declare -A max_len=([asf]=4096 [pts]=4096 [model]=16384 [model_fields]=32768)
status=0
for target in asf pts model model_fields; do
  # Work on a copy so that the committed seed corpus stays small.
  corpus=$(mktemp -d)
  trap 'rm -rf "$corpus"' EXIT
  if [ "$target" = model_fields ]; then
    AAM_FUZZ_WRITE_SEED="$corpus" "$build/tests/fuzz/fuzz_$target" >/dev/null
  else
    cp "$root/tests/fuzz/corpus/$target/"* "$corpus/"
  fi
  log="$build/fuzz_$target.log"
  rc=0
  "$build/tests/fuzz/fuzz_$target" "$corpus" -max_total_time="$seconds" \
    -max_len="${max_len[$target]}" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$build/fuzz_$target-" ${AAM_FUZZ_SEED:+-seed="$AAM_FUZZ_SEED"} >"$log" 2>&1 || rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -n 1 | cut -d' ' -f2)
  if [ "$rc" -ne 0 ]; then
    echo "fuzz_$target: FAILED (exit $rc) after ${execs:-?} executions, cov ${cov:-?}; see $log"
    grep -m 5 -E 'ERROR|SUMMARY|Test unit written' "$log" || true
    status=1
  else
    echo "fuzz_$target: ${execs:-?} executions in ${seconds}s, cov: ${cov:-?}"
  fi
  rm -rf "$corpus"
  trap - EXIT
done
exit "$status"
