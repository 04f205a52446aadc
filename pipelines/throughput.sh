#!/usr/bin/env bash
# How fast aamtrack runs on an image sequence: no display and no clock
# (fakesink sync=false); prints frames per second of the whole pipeline.
#   throughput.sh [MODEL] [PATTERN] [START]
source "$(dirname "$0")/common.sh"
MODEL="${1:-$DEFAULT_MODEL}"
PATTERN="${2:-$DEFAULT_SEQUENCE}"
START="${3:-0}"
need_model "$MODEL"
need_sequence "$PATTERN" "$START"
need_aamtrack
image_decoder "$PATTERN"

frames=0
# shellcheck disable=SC2059
while [ -f "$(printf "$PATTERN" $((START + frames)))" ]; do
  frames=$((frames + 1))
done
begin=$(date +%s.%N)
# The queue puts decoding and tracking on two threads, as in a live pipeline.
run multifilesrc location="$PATTERN" start-index="$START" index="$START" \
    caps="${DECODE[0]}" "${DECODE[@]:1}" ! videoconvert ! queue \
    ! aamtrack model="$MODEL" post-messages=false ! fakesink sync=false \
    > /dev/null
end=$(date +%s.%N)
awk -v n="$frames" -v t0="$begin" -v t1="$end" \
    'BEGIN { t = t1 - t0; printf "%d frames in %.2f s: %.1f fps (decode + track)\n", n, t, n / t }'
