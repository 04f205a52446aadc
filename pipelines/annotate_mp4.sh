#!/usr/bin/env bash
# A video file to an annotated MP4 (H.264): landmarks, mesh and ids burnt in.
#   annotate_mp4.sh [MODEL] [FILE] [OUT.mp4]
source "$(dirname "$0")/common.sh"
MODEL="${1:-$DEFAULT_MODEL}"
FILE="${2:-$DEFAULT_VIDEO}"
OUT="${3:-$AAM_ROOT/out/annotated.mp4}"
need_model "$MODEL"
need_file "$FILE" "video" "make one with pipelines/make_synth_video.sh"
need_aamtrack
need_element x264enc "gstreamer1.0-plugins-ugly"
mkdir -p "$(dirname "$OUT")"
# Converted to I420 before aamoverlay, so that it draws the chroma itself
# (in colour, whatever the decoder gave) and x264enc takes its output as is.
run filesrc location="$FILE" ! decodebin ! videoconvert \
    ! aamtrack model="$MODEL" ! videoconvert ! video/x-raw,format=I420 \
    ! aamoverlay box=true \
    ! x264enc speed-preset=veryfast ! mp4mux ! filesink location="$OUT"
echo "wrote $OUT" >&2
