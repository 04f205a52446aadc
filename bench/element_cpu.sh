#!/usr/bin/env bash
# The element's share of one core on a live-rate 640x480, 30 frames/s stream
# (issue "Performance": <= 10 % of one core). Real video: the FGNet talking
# face (../shared/data), 200 frames centre-cropped from 720x576 to 640x480,
# played forwards then backwards (400 frames, 13.3 s at 30 frames/s), tracked
# with a person-specific model built from frames 0, 10, ..., 90.
#   filesrc ! rawvideoparse (I420, 30/1) ! ELEMENT ! fakesink sync=true
# runs in real time with ELEMENT = identity and = aamtrack; the element's
# share of a core is (CPU time with aamtrack - CPU time with identity) / wall
# time. Prints both runs, the share and aamtrack's tracking states.
#   bench/element_cpu.sh [BUILD_DIR] [DATA_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
data=${2:-../shared/data}/talking_face
if [ ! -d "$data/images" ]; then
  echo "element_cpu.sh: $data not found (the FGNet talking face); nothing measured" >&2
  exit 1
fi
out=out/bench/element_cpu
mkdir -p "$out/train"
export GST_PLUGIN_PATH="$PWD/$build/gst"
if [ ! -f "$out/talking.aam" ]; then
  for i in 00000 00010 00020 00030 00040 00050 00060 00070 00080 00090; do
    ln -sf "$PWD/$data/images/franck_$i.jpg" "$out/train/franck_$i.jpg"
    ln -sf "$PWD/$data/points/franck_$i.pts" "$out/train/franck_$i.pts"
  done
  "$build/tools/aam-build" --shape-variance 0.99 --combined-variance 0.99 --texture-variance 0.98 --combined-modes 0 \
    --out "$out/talking.aam" "$out/train" >/dev/null
fi
if [ ! -f "$out/seq.i420" ]; then
  gst-launch-1.0 -q multifilesrc location="$data/images/franck_%05d.jpg" index=0 stop-index=199 \
    caps=image/jpeg,framerate=25/1 ! jpegdec ! videoconvert ! videocrop left=40 right=40 top=48 bottom=48 \
    ! video/x-raw,format=I420,width=640,height=480 ! filesink location="$out/one.i420"
  python3 - "$out" <<'PY'
import sys
out = sys.argv[1]
data = open(f"{out}/one.i420", "rb").read()
size = 640 * 480 * 3 // 2
frames = [data[i:i + size] for i in range(0, len(data), size)]
open(f"{out}/seq.i420", "wb").write(b"".join(frames + frames[::-1]))
PY
fi
frames=$(( $(stat -c %s "$out/seq.i420") / (640 * 480 * 3 / 2) ))
run() {  # element... ; prints "wall cpu"
  /usr/bin/time -f "%e %U %S" -o "$out/time.txt" gst-launch-1.0 -q filesrc location="$out/seq.i420" \
    blocksize=$((640 * 480 * 3 / 2)) ! rawvideoparse width=640 height=480 format=i420 framerate=30/1 \
    ! "$@" ! fakesink sync=true >/dev/null
  awk '{printf "%.2f %.3f", $1, $2 + $3}' "$out/time.txt"
}
printf "machine: %s, %s cores; %d frames of 640x480 I420 at 30 frames/s\n" \
  "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)" "$(nproc)" "$frames"
read -r wall_i cpu_i <<< "$(run identity)"
read -r wall_a cpu_a <<< "$(run aamtrack model="$out/talking.aam")"
printf "%-10s %8s %8s\n" element "wall s" "CPU s"
printf "%-10s %8.2f %8.3f\n" identity "$wall_i" "$cpu_i" aamtrack "$wall_a" "$cpu_a"
printf "aamtrack: %.1f %% of one core (%.2f ms CPU per frame)\n" \
  "$(echo "($cpu_a - $cpu_i) * 100 / $wall_a" | bc -l)" "$(echo "($cpu_a - $cpu_i) * 1000 / $frames" | bc -l)"
# The states aamtrack reported over the same frames (not timed).
GST_PLUGIN_PATH="$PWD/$build/gst" "$build/gst/aam-track" --model "$out/talking.aam" --out "$out/fits.jsonl" \
  "$data/images/franck_%05d.jpg" >/dev/null 2>&1 || true
echo "tracking states over the original 200 frames (aam-track):" \
  "$(grep -o '"state": "[a-z]*"' "$out/fits.jsonl" | sort | uniq -c | xargs)"
