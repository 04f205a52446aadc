#!/usr/bin/env bash
# Instructions executed by Tracker::Process (callgrind) while tracking the
# FGNet talking-face frames 100-199 with the person-specific model of
# `aam-eval talking`: a count that does not depend on what else the machine
# is doing, for comparing two builds (e.g. before and after a change).
#   bench/callgrind_tracking.sh BUILD_DIR [DATA_DIR [AAM_EVAL_OPTION...]]
# (DATA_DIR default ../shared/data; the options are added to aam-eval's,
# e.g. --norm robust or --norm l2)
set -euo pipefail
build=${1:?usage: bench/callgrind_tracking.sh BUILD_DIR [DATA_DIR]}
data=${2:-$(dirname "$0")/../../shared/data}
shift $(( $# >= 2 ? 2 : $# ))
command -v valgrind >/dev/null || { echo "callgrind_tracking: valgrind is not installed" >&2; exit 1; }
[ -d "$data/talking_face" ] || { echo "callgrind_tracking: $data/talking_face is absent" >&2; exit 1; }
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
valgrind --tool=callgrind --callgrind-out-file="$out/cg" --toggle-collect='aam::Tracker::Process(cv::Mat const&, std::vector*' \
  "$build/tools/aam-eval" talking --data "$data/talking_face" --threads 1 \
  --shape-variance 0.99 --combined-variance 0.99 --texture-variance 0.98 --combined-modes 0 "$@" >"$out/log" 2>&1 \
  || { cat "$out/log" >&2; exit 1; }
grep -E "tracked|mean point error" "$out/log" | head -3
ir=$(callgrind_annotate "$out/cg" 2>/dev/null | sed -n 's/^ *\([0-9,]*\) .*PROGRAM TOTALS.*/\1/p' | tr -d ,)
echo "Tracker::Process: ${ir} instructions (100 frames)"
