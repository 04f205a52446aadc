#!/usr/bin/env bash
# Two builds' bench_tracking on the same benchmarks, run alternately (old,
# new, old, new, ...) so that the machine's slow and fast phases fall on
# both alike; prints each benchmark's minimum and median per build, in
# microseconds (CPU time; real time for .../real_time benchmarks), and the
# ratio of the medians (new / old).
#   bench/compare_builds.sh OLD_BUILD NEW_BUILD FILTER [ROUNDS] [DATA_DIR]
# FILTER is a --benchmark_filter regex; ROUNDS defaults to 5, DATA_DIR to
# ../shared/data (for the face benchmarks). An old build is made with e.g.
#   git worktree add /tmp/old COMMIT && meson setup /tmp/oldbuild /tmp/old \
#     && ninja -C /tmp/oldbuild bench/bench_tracking
set -euo pipefail
old=${1:?usage: bench/compare_builds.sh OLD_BUILD NEW_BUILD FILTER [ROUNDS] [DATA_DIR]}
new=${2:?usage: bench/compare_builds.sh OLD_BUILD NEW_BUILD FILTER [ROUNDS] [DATA_DIR]}
filter=${3:?usage: bench/compare_builds.sh OLD_BUILD NEW_BUILD FILTER [ROUNDS] [DATA_DIR]}
rounds=${4:-5}
data=${5:-$(dirname "$0")/../../shared/data}
for b in "$old" "$new"; do
  [ -x "$b/bench/bench_tracking" ] || { echo "compare_builds: $b/bench/bench_tracking is not built" >&2; exit 1; }
done
out=$(mktemp)
log=$(mktemp)
trap 'rm -f "$out" "$log"' EXIT
for _ in $(seq "$rounds"); do
  for which in old new; do
    dir=$old; [ "$which" = new ] && dir=$new
    if ! AAM_DATA_DIR="$data" "$dir/bench/bench_tracking" --benchmark_filter="$filter" --benchmark_min_time=1 \
        >"$log" 2>&1; then
      echo "compare_builds: $dir/bench/bench_tracking failed:" >&2
      cat "$log" >&2
      exit 1
    fi
    # Columns: name, real time, unit, CPU time, unit, iterations. The CPU
    # time, except for .../real_time benchmarks (threads, searches), whose
    # real time is the figure. A benchmark skipped with an error (its data
    # absent) has no numbers: reported, not compared.
    awk -v w="$which" '/^BM_/ {
        if ($2 !~ /^[0-9.]+$/) { print "compare_builds: skipped: " $0 > "/dev/stderr"; next }
        t = $4; u = $5; if ($1 ~ /real_time/) { t = $2; u = $3 }
        if (u == "ns") t /= 1000; else if (u == "ms") t *= 1000; else if (u == "s") t *= 1e6
        print w, $1, t }' "$log" >>"$out"
  done
done
python3 - "$out" <<'EOF'
import collections, statistics, sys
runs = collections.defaultdict(list)
for line in open(sys.argv[1]):
    which, name, us = line.split()
    runs[(name, which)].append(float(us))
for name in sorted({n for n, _ in runs}):
    o, n = runs.get((name, "old"), []), runs.get((name, "new"), [])
    if not o or not n:
        continue
    print(f"{name:45s} old: min {min(o):9.1f} median {statistics.median(o):9.1f} us | "
          f"new: min {min(n):9.1f} median {statistics.median(n):9.1f} us | new/old {statistics.median(n) / statistics.median(o):.2f}"
          f" ({len(n)} rounds)")
EOF
