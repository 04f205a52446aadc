#!/usr/bin/env bash
# Tracking in a video file, drawn on screen.
#   file.sh [MODEL] [FILE]
# Default FILE: out/synth/sequence.mp4 (make it with make_synth_video.sh).
source "$(dirname "$0")/common.sh"
MODEL="${1:-$DEFAULT_MODEL}"
FILE="${2:-$DEFAULT_VIDEO}"
need_model "$MODEL"
need_file "$FILE" "video" "make one with pipelines/make_synth_video.sh"
need_aamtrack
run filesrc location="$FILE" ! decodebin ! videoconvert \
    ! aamtrack model="$MODEL" ! aamoverlay ! videoconvert ! "${SINK[@]}"
