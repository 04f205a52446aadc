#!/usr/bin/env bash
# Frames from a camera to numbered PNGs: the images to annotate (aam-build
# reads them with their .asf/.pts) for a model of one's own object.
#   capture.sh [OUT_DIR=out/capture] [RATE=2] [DEVICE=/dev/video0]
# RATE is the number of frames kept per second (videorate drop-only): with a
# 30 fps camera, RATE=2 keeps every 15th frame. Ctrl-C stops (EOS, so the
# last file is whole). WEBCAM_SRC replaces the source (e.g.
# "videotestsrc num-buffers=60"); VIDEO_SINK is unused.
source "$(dirname "$0")/common.sh"
OUT_DIR="${1:-$AAM_ROOT/out/capture}"
RATE="${2:-2}"
DEVICE="${3:-/dev/video0}"
[[ "$RATE" =~ ^[1-9][0-9]*$ ]] || die "RATE '$RATE' is not a positive whole number of frames per second"
read -r -a SRC <<< "${WEBCAM_SRC:-v4l2src device=$DEVICE}"
if [ -z "${WEBCAM_SRC:-}" ]; then
  [ -e "$DEVICE" ] || die "camera '$DEVICE' not found"
fi
mkdir -p "$OUT_DIR" || die "cannot create '$OUT_DIR'"
[ -w "$OUT_DIR" ] || die "cannot write in '$OUT_DIR'"
# Numbered after the files already there, so a second capture adds frames.
first=0
while [ -e "$(printf '%s/frame_%05d.png' "$OUT_DIR" "$first")" ]; do first=$((first + 1)); done
run "${SRC[@]}" ! videoconvert ! videorate drop-only=true max-rate="$RATE" \
    ! pngenc ! multifilesink location="$OUT_DIR/frame_%05d.png" index="$first"
echo "capture.sh: frames in $OUT_DIR (annotate them, then: aam-build --out MODEL.aam $OUT_DIR)" >&2
