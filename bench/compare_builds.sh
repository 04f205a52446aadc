#!/usr/bin/env bash
# Two builds' bench_tracking on the same benchmarks, run alternately (old,
# new, old, new, ...) so that the machine's slow and fast phases fall on
# both alike; prints each benchmark's minimum and median per build, in
# microseconds, and the ratio of the medians (new / old).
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
trap 'rm -f "$out"' EXIT
for _ in $(seq "$rounds"); do
  for which in old new; do
    dir=$old; [ "$which" = new ] && dir=$new
    # Columns: name, real time, unit, CPU time, unit (the CPU time is used).
    AAM_DATA_DIR="$data" "$dir/bench/bench_tracking" --benchmark_filter="$filter" --benchmark_min_time=1 2>/dev/null |
      awk -v w="$which" '/^BM_/ { t = $4; u = $5; if (u == "ns") t /= 1000; else if (u == "ms") t *= 1000; print w, $1, t }' >>"$out"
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
