#!/usr/bin/env bash
# Pipeline throughput (issue "Performance", item 5): the synthetic sequence as
# raw frames through `... ! ELEMENT ! fakesink sync=false`, with ELEMENT =
# identity (the pipeline's own cost), aamtrack, and gst-plugins-bad's
# cvtracker (KCF, MedianFlow; box-only trackers). Prints frames/s and the
# element's cost per frame (its time minus identity's), median of 3 runs.
#   bench/pipeline_throughput.sh [BUILD_DIR] [LOOPS]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
loops=${2:-20}
out=out/bench
mkdir -p "$out"
export GST_PLUGIN_PATH="$PWD/$build/gst"
[ -d "$out/synth" ] || "$build/tools/aam-synth" --out "$out/synth" >/dev/null
[ -f "$out/cassette.aam" ] || "$build/tools/aam-build" --out "$out/cassette.aam" "$out/synth/train" >/dev/null
# Decode once into raw GRAY8 and RGB files: the sequence forwards then
# backwards (600 frames, no jump, so the object is tracked throughout and
# only the first frame runs Algorithm 1), repeated `loops` times.
if [ ! -f "$out/seq.$loops.gray" ]; then
  for fmt in GRAY8 RGB; do
    gst-launch-1.0 -q multifilesrc location="$out/synth/sequence/frame_%05d.png" index=0 stop-index=299 \
      caps=image/png,framerate=25/1 ! pngdec ! videoconvert ! video/x-raw,format=$fmt \
      ! filesink location="$out/one.$fmt"
  done
  python3 - "$out" "$loops" <<'PY'
import sys
out, loops = sys.argv[1], int(sys.argv[2])
for fmt, ext, bpp in (("GRAY8", "gray", 1), ("RGB", "rgb", 3)):
    data = open(f"{out}/one.{fmt}", "rb").read()
    size = 176 * 144 * bpp
    frames = [data[i:i + size] for i in range(0, len(data), size)]
    with open(f"{out}/seq.{loops}.{ext}", "wb") as f:
        for _ in range(loops):
            f.write(b"".join(frames + frames[::-1]))
PY
fi
frames=$((600 * loops))
run() {  # file format element...
  local file=$1 fmt=$2; shift 2
  local best=()
  for _ in 1 2 3; do
    local t0 t1
    t0=$(date +%s.%N)
    gst-launch-1.0 -q filesrc location="$file" blocksize=$((176 * 144 * (fmt == 1 ? 1 : 3))) \
      ! rawvideoparse width=176 height=144 format=$([ "$fmt" = 1 ] && echo gray8 || echo rgb) framerate=25/1 \
      ! "$@" ! fakesink sync=false >/dev/null
    t1=$(date +%s.%N)
    best+=("$(echo "$t1 - $t0" | bc -l)")
  done
  printf '%s\n' "${best[@]}" | sort -g | sed -n 2p
}
printf "machine: %s, %s cores; %d QCIF frames per run\n" "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)" "$(nproc)" "$frames"
printf "%-34s %10s %12s %16s\n" element "wall s" "frames/s" "element ms/frame"
base_gray=$(run "$out/seq.$loops.gray" 1 identity)
base_rgb=$(run "$out/seq.$loops.rgb" 3 identity)
row() { printf "%-34s %10.3f %12.0f %16.4f\n" "$1" "$2" "$(echo "$frames / $2" | bc -l)" "$(echo "($2 - $3) * 1000 / $frames" | bc -l)"; }
row "identity (GRAY8)" "$base_gray" "$base_gray"
row "aamtrack (GRAY8)" "$(run "$out/seq.$loops.gray" 1 aamtrack model="$out/cassette.aam")" "$base_gray"
row "aamtrack post-messages=false" "$(run "$out/seq.$loops.gray" 1 aamtrack model="$out/cassette.aam" post-messages=false)" "$base_gray"
row "identity (RGB)" "$base_rgb" "$base_rgb"
row "aamtrack (RGB)" "$(run "$out/seq.$loops.rgb" 3 aamtrack model="$out/cassette.aam")" "$base_rgb"
# The object's first box in the sequence, for the box trackers.
box=$(sed -n 2p "$out/synth/sequence/groundtruth.csv" | awk -F, '{minx=1e9;miny=1e9;maxx=0;maxy=0; for(i=3;i<=NF;i+=2){if($i<minx)minx=$i;if($i>maxx)maxx=$i;if($(i+1)<miny)miny=$(i+1);if($(i+1)>maxy)maxy=$(i+1)}; printf "%d %d %d %d", minx, miny, maxx-minx, maxy-miny}')
read -r bx by bw bh <<< "$box"
for algo in KCF MedianFlow; do
  row "cvtracker $algo (RGB)" "$(run "$out/seq.$loops.rgb" 3 cvtracker algorithm=$algo draw-rect=false object-initial-x=$bx object-initial-y=$by object-initial-width=$bw object-initial-height=$bh)" "$base_rgb"
done
