#!/usr/bin/env bash
# The demo: synthetic DAT-cassette data (the paper's experiment), its model,
# and the aamtrack GStreamer element tracking the whole test sequence.
# Writes out/demo/{synth,cassette.aam,fits.jsonl,tracked.mp4} and prints the
# model summary, the accuracy against the ground truth and the frame rate.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup-deps.sh
builddir=${AAM_BUILD_DIR:-build}
[ -f "$builddir/build.ninja" ] || meson setup "$builddir" --buildtype=release >/dev/null
ninja -C "$builddir" >/dev/null
out=out/demo
mkdir -p "$out"
"$builddir/tools/aam-synth" --out "$out/synth"
"$builddir/tools/aam-build" --name cassette --out "$out/cassette.aam" "$out/synth/train"
export GST_PLUGIN_PATH="$PWD/$builddir/gst"
start=$(date +%s.%N)
"$builddir/gst/aam-track" --model "$out/cassette.aam" --out "$out/fits.jsonl" \
  --video "$out/tracked.mp4" "$out/synth/sequence/frame_%05d.png"
end=$(date +%s.%N)
frames=$(wc -l < "$out/fits.jsonl")
awk -v n="$frames" -v a="$start" -v b="$end" 'BEGIN { printf "aam-track: %d frames in %.2f s = %.0f frames/s (PNG decoding, tracking, overlay and x264 encoding)\n", n, b - a, n / (b - a) }'
"$builddir/tools/aam-score" --truth "$out/synth/sequence/groundtruth.csv" --fits "$out/fits.jsonl"
echo "demo: wrote $out/fits.jsonl and $out/tracked.mp4"
