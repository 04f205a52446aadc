# Sourced by the pipeline scripts: paths, defaults and helpers.
# Environment knobs (all optional):
#   AAM_BUILD_DIR  meson build dir holding gst/libgstaam.so (default <root>/build;
#                  installed scripts use the installed plugin unless it is set)
#   VIDEO_SINK     display sink or sink chain (default autovideosink; fakesink =
#                  headless; e.g. "videoscale ! video/x-raw,width=320 ! ximagesink";
#                  split into words, so property values may not hold spaces)
#   GST_LAUNCH     gst-launch command (default "gst-launch-1.0 -e": Ctrl-C
#                  sends EOS, so files are finalised)
set -euo pipefail

AAM_PIPELINES_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
AAM_ROOT="$(cd "$AAM_PIPELINES_DIR/.." && pwd)"
if [ -f "$AAM_PIPELINES_DIR/installed_layout.sh" ]; then
  # Installed by meson into <datadir>/aamtrack/pipelines: the plugin
  # installed with it, then (when set) a build dir, then GStreamer's own.
  source "$AAM_PIPELINES_DIR/installed_layout.sh"
  export GST_PLUGIN_PATH="${AAM_BUILD_DIR:+$AAM_BUILD_DIR/gst:}$AAM_INSTALLED_PLUGIN_DIR${GST_PLUGIN_PATH:+:$GST_PLUGIN_PATH}"
else
  AAM_BUILD_DIR="${AAM_BUILD_DIR:-$AAM_ROOT/build}"
  # The uninstalled plugin first; an installed one is still found after it.
  export GST_PLUGIN_PATH="$AAM_BUILD_DIR/gst${GST_PLUGIN_PATH:+:$GST_PLUGIN_PATH}"
fi

# The first of the given paths that exists (else the first).
first_existing() {
  local p
  for p in "$@"; do [ -e "$p" ] && { echo "$p"; return; }; done
  echo "$1"
}

# Defaults: the synthetic data of `aam-synth --out out/synth` and a model
# built from it with `aam-build --out cassette.aam out/synth/train` (the
# project README), or what tools/demo.sh wrote into out/demo/.
DEFAULT_MODEL="$(first_existing "$AAM_ROOT/cassette.aam" \
    "$AAM_ROOT/out/cassette.aam" "$AAM_ROOT/out/demo/cassette.aam" \
    "$AAM_ROOT/models/cassette.aam")"
DEFAULT_SYNTH="$(first_existing "$AAM_ROOT/out/synth" "$AAM_ROOT/out/demo/synth")"
DEFAULT_SEQUENCE="$DEFAULT_SYNTH/sequence/frame_%05d.png"
DEFAULT_VIDEO="$DEFAULT_SYNTH/sequence.mp4"

VIDEO_SINK="${VIDEO_SINK:-autovideosink}"
read -r -a SINK <<< "$VIDEO_SINK"
[ ${#SINK[@]} -gt 0 ] || SINK=(autovideosink)
read -r -a LAUNCH <<< "${GST_LAUNCH:-gst-launch-1.0 -e}"

die() { echo "$(basename "$0"): $*" >&2; exit 1; }
skip() { echo "$(basename "$0"): skipped: $*" >&2; exit 77; }

need_file() { [ -f "$1" ] || die "$2 '$1' not found${3:+ ($3)}"; }
# A model file, or the short name of a shipped one (face): aamtrack
# resolves names itself (AAM_MODEL_PATH, then the models directory).
need_model() {
  if [[ "$1" != */* && "$1" != *.aam && ! -e "$1" && "$1" =~ ^[A-Za-z][A-Za-z0-9_.-]*$ ]]; then
    return 0
  fi
  need_file "$1" "model" "build one with aam-build, see pipelines/README.md"
}
need_element() {
  # Not --exists: it also demands the plugin be at least GStreamer's version.
  gst-inspect-1.0 "$1" >/dev/null 2>&1 || die "GStreamer element '$1' not found${2:+ ($2)}"
}
need_aamtrack() {
  need_element aamtrack "build the project: meson setup build && ninja -C build; or set AAM_BUILD_DIR"
}

# The first file of a printf-style pattern must exist.
need_sequence() {
  local first
  # shellcheck disable=SC2059
  first="$(printf "$1" "$2")"
  need_file "$first" "first image" "pattern '$1', start number $2"
}

# The decoder for an image pattern, by extension, into the array DECODE
# (caps first). Sets a variable rather than printing, so that die() ends
# the script and not a command-substitution subshell.
image_decoder() {
  case "${1,,}" in
    *.jpg|*.jpeg) DECODE=("image/jpeg,framerate=25/1" ! jpegdec) ;;
    *.png) DECODE=("image/png,framerate=25/1" ! pngdec) ;;
    *) die "unsupported image type '$1' (use .jpg, .jpeg or .png, or a video file)" ;;
  esac
}

# The source chain for INPUT into the array SOURCE: a printf-style image
# pattern (frame_%05d.png) from START, or a video file through decodebin.
source_chain() {
  local input="$1" start="${2:-0}"
  if [[ "$input" == *%* ]]; then
    need_sequence "$input" "$start"
    image_decoder "$input"
    SOURCE=(multifilesrc location="$input" start-index="$start" index="$start"
            caps="${DECODE[0]}" "${DECODE[@]:1}")
  elif [ -f "$input" ]; then
    SOURCE=(filesrc location="$input" ! decodebin)
  elif [ -d "$input" ]; then
    die "input '$input' is a directory (give an image pattern such as '$input/frame_%05d.png', or a video file)"
  else
    die "input '$input' not found (an image pattern such as frame_%05d.png, or a video file)"
  fi
}

# facedetect with the frontal-face cascade of Debian's opencv-data, into the
# array FACEDETECT; display=false keeps its drawing out of the frame.
# facedetect also loads nose, mouth and eye-pair cascades when it is created,
# before any property applies, and opencv-data does not ship those
# (haarcascade_mcs_*): OpenCV then logs three errors per element and
# facedetect simply skips those features. OPENCV_LOG_LEVEL=FATAL (unless the
# caller set it) keeps the log clean; faces are detected the same.
facedetect_chain() {
  local cascades=/usr/share/opencv4/haarcascades
  local face="$cascades/haarcascade_frontalface_default.xml"
  need_file "$face" "face cascade" "install opencv-data"
  export OPENCV_LOG_LEVEL="${OPENCV_LOG_LEVEL:-FATAL}"
  FACEDETECT=(facedetect display=false profile="$face")
}

run() {
  echo "+ ${LAUNCH[*]} $*" >&2
  "${LAUNCH[@]}" "$@"
}
