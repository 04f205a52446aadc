#!/usr/bin/env bash
# Tracking in a numbered image sequence (.jpg or .png), drawn on screen.
#   sequence.sh [MODEL] [PATTERN] [START]
# PATTERN is printf-style, e.g. images/franck_%05d.jpg; START its first index.
source "$(dirname "$0")/common.sh"
MODEL="${1:-$DEFAULT_MODEL}"
PATTERN="${2:-$DEFAULT_SEQUENCE}"
START="${3:-0}"
need_model "$MODEL"
need_sequence "$PATTERN" "$START"
need_aamtrack
image_decoder "$PATTERN"
run multifilesrc location="$PATTERN" start-index="$START" index="$START" \
    caps="${DECODE[0]}" "${DECODE[@]:1}" ! videoconvert \
    ! aamtrack model="$MODEL" ! aamoverlay ! videoconvert ! "${SINK[@]}"
