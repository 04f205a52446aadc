#!/usr/bin/env bash
# A face detector as the prior: facedetect's "face" boxes (ROI metas) start
# the tracks (aamtrack init=roi, each track's ROI parent_id = the box's id);
# needs a face model.
#   detector.sh [MODEL] [INPUT] [START]
# INPUT: an image pattern (frame_%05d.png, START its first index) or a video
# file. facedetect is in gst-plugins-bad's OpenCV plugin
# (gstreamer1.0-opencv); exits 77 when it is not installed.
source "$(dirname "$0")/common.sh"
MODEL="${1:-$DEFAULT_MODEL}"
INPUT="${2:-$DEFAULT_SEQUENCE}"
START="${3:-0}"
gst-inspect-1.0 facedetect >/dev/null 2>&1 || skip "facedetect not installed (gstreamer1.0-opencv)"
need_model "$MODEL"
need_aamtrack
source_chain "$INPUT" "$START"
facedetect_chain
# facedetect wants RGB.
run "${SOURCE[@]}" ! videoconvert ! "${FACEDETECT[@]}" ! videoconvert \
    ! aamtrack model="$MODEL" init=roi ! aamoverlay box=true ! videoconvert \
    ! "${SINK[@]}"
