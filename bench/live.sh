#!/usr/bin/env bash
# Live streams (issue "Live streams never fall behind"): runs bench_live's
# three measurements with the shipped face model (IMM, 640x480) and a
# person-specific talking-face model (720x576, built here from frames 0,
# 10, ..., 90 with default aam-build options), and prints them.
#   bench/live.sh [BUILD_DIR] [DATA_DIR] [MAX_STREAMS]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
data=${2:-../shared/data}
max=${3:-64}
if [ ! -d "$data/talking_face/images" ] || [ ! -d "$data/imm_face_db" ]; then
  echo "live.sh: $data (the talking face and IMM) not found; nothing measured" >&2
  exit 1
fi
export GST_PLUGIN_PATH="$PWD/$build/gst"
out=out/bench/live
mkdir -p "$out/train" "$out/frames"
for i in 00000 00010 00020 00030 00040 00050 00060 00070 00080 00090; do
  ln -sf "$PWD/$data/talking_face/images/franck_$i.jpg" "$out/train/franck_$i.jpg"
  ln -sf "$PWD/$data/talking_face/points/franck_$i.pts" "$out/train/franck_$i.pts"
done
[ -f "$out/talking.aam" ] || "$build/tools/aam-build" --out "$out/talking.aam" "$out/train" >/dev/null
for f in "$PWD/$data"/talking_face/images/franck_00*.jpg "$PWD/$data"/talking_face/images/franck_001[0-9]*.jpg; do
  ln -sf "$f" "$out/frames/$(basename "$f")"
done
b="$build/bench/bench_live"
echo "== live, nothing in view"
"$b" nothing --model face --size 640x480
"$b" nothing --model "$out/talking.aam" --size 720x576
echo "== acquisition: the talking face after 3 s of empty frames"
"$b" acquire --model "$out/talking.aam" --frames "$out/frames" --empty 75 --runs 10 --fps 25
echo "== init=roi, 256 boxes per frame, search-budget=20"
"$b" roi --model face --boxes 256 --budget 20 --frames 100
echo "== many streams"
"$b" streams --model face --image "$data/imm_face_db/25-1m.jpg" --max "$max"
