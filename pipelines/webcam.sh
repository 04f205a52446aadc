#!/usr/bin/env bash
# Live tracking from a camera, drawn on screen.
#   webcam.sh [MODEL] [DEVICE]
# WEBCAM_SRC replaces the source (e.g. "videotestsrc num-buffers=50").
source "$(dirname "$0")/common.sh"
MODEL="${1:-$DEFAULT_MODEL}"
DEVICE="${2:-/dev/video0}"
need_model "$MODEL"
need_aamtrack
read -r -a SRC <<< "${WEBCAM_SRC:-v4l2src device=$DEVICE}"
if [ -z "${WEBCAM_SRC:-}" ]; then
  [ -e "$DEVICE" ] || die "camera '$DEVICE' not found"
fi
# videoconvert only converts formats aamtrack cannot read (e.g. YUY2 from
# most webcams); I420/NV12/GRAY8 pass through untouched.
run "${SRC[@]}" ! videoconvert ! aamtrack model="$MODEL" ! aamoverlay \
    ! videoconvert ! "${SINK[@]}"
