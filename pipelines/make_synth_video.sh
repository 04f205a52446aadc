#!/usr/bin/env bash
# Encodes an image sequence into a plain H.264 MP4 (25 fps): the default
# input of file.sh and annotate_mp4.sh.
#   make_synth_video.sh [PATTERN] [OUT.mp4] [START]
source "$(dirname "$0")/common.sh"
PATTERN="${1:-$DEFAULT_SEQUENCE}"
OUT="${2:-$DEFAULT_VIDEO}"
START="${3:-0}"
need_sequence "$PATTERN" "$START"
need_element x264enc "gstreamer1.0-plugins-ugly"
image_decoder "$PATTERN"
mkdir -p "$(dirname "$OUT")"
run multifilesrc location="$PATTERN" start-index="$START" index="$START" \
    caps="${DECODE[0]}" "${DECODE[@]:1}" ! videoconvert \
    ! x264enc speed-preset=veryfast ! mp4mux ! filesink location="$OUT"
echo "wrote $OUT" >&2
