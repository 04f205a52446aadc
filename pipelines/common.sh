# Sourced by the pipeline scripts: paths, defaults and helpers.
# Environment knobs (all optional):
#   AAM_BUILD_DIR  meson build dir holding gst/libgstaam.so (default <root>/build;
#                  installed scripts use the installed plugin unless it is set)
#   VIDEO_SINK     display sink (default autovideosink; fakesink = headless)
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
read -r -a LAUNCH <<< "${GST_LAUNCH:-gst-launch-1.0 -e}"

die() { echo "$(basename "$0"): $*" >&2; exit 1; }
skip() { echo "$(basename "$0"): skipped: $*" >&2; exit 77; }

need_file() { [ -f "$1" ] || die "$2 '$1' not found${3:+ ($3)}"; }
need_model() {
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

# The decoder for an image pattern, by extension.
image_decoder() {
  case "${1,,}" in
    *.jpg|*.jpeg) echo "image/jpeg,framerate=25/1 ! jpegdec" ;;
    *.png) echo "image/png,framerate=25/1 ! pngdec" ;;
    *) die "unsupported image type '$1' (use .jpg, .jpeg or .png)" ;;
  esac
}

run() {
  echo "+ ${LAUNCH[*]} $*" >&2
  "${LAUNCH[@]}" "$@"
}
