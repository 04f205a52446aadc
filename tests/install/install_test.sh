#!/usr/bin/env bash
# The installed layout, used from the installed tree only:
#   meson install --no-rebuild --destdir $TMP, then
#   * the install rpaths are $ORIGIN-relative (readelf -d) and name no build dir;
#   * gst-inspect-1.0 finds aamtrack in <prefix>/<libdir>/gstreamer-1.0 with
#     no LD_LIBRARY_PATH (the plugin's rpath finds libgstaammeta-1.0);
#   * installed tools run (aam-info, aam-track: the latter links libgstaammeta),
#     and find the installed face model by its short name;
#   * a C program compiled against the installed gstaammeta-1.0.pc (plain and
#     with --define-prefix) writes a meta and reads it back;
#   * the Python test (tests/python/gi_fits_test.py) runs with the installed
#     typelib, plugin and tools;
#   * an installed pipeline script finds the installed plugin by itself.
# Arguments: BUILD_DIR MESON PREFIX BINDIR LIBDIR DATADIR PLUGINS_DIR GI_TEST|-
set -euo pipefail
BUILD=$1 MESON=$2 PREFIX=$3 BINDIR=$4 LIBDIR=$5 DATADIR=$6 PLUGINS_DIR=$7 GI_TEST=$8

fail() { echo "install_test: FAIL: $*" >&2; exit 1; }
TMP="$(mktemp -d "${TMPDIR:-/tmp}/aam-install-test.XXXXXX")"
trap 'rm -rf "$TMP"' EXIT
DEST="$TMP/dest"
ROOT="$DEST$PREFIX"
# Relative option values are under the prefix.
under() { case "$1" in /*) echo "$DEST$1" ;; *) echo "$ROOT/$1" ;; esac; }
BIN="$(under "$BINDIR")" LIB="$(under "$LIBDIR")" PLUGINS="$(under "$PLUGINS_DIR")"
SHARE="$(under "$DATADIR")/aamtrack"

# A clean environment: nothing from the build tree or the test harness.
unset LD_LIBRARY_PATH GST_PLUGIN_PATH GI_TYPELIB_PATH PKG_CONFIG_PATH AAM_BUILD_DIR
export GST_REGISTRY="$TMP/registry.bin"

"$MESON" install -C "$BUILD" --no-rebuild --destdir "$DEST" >"$TMP/install.log" 2>&1 \
  || { cat "$TMP/install.log" >&2; fail "meson install failed"; }

for f in "$PLUGINS/libgstaam.so" "$BIN/aam-track" "$BIN/aam-info" "$LIB/libgstaammeta-1.0.so.0" \
         "$LIB/pkgconfig/gstaammeta-1.0.pc" "$SHARE/pipelines/common.sh" \
         "$SHARE/pipelines/read_fits.py" "$SHARE/pipelines/README.md" \
         "$SHARE/pipelines/sequence.sh" "$SHARE/pipelines/installed_layout.sh"; do
  [ -e "$f" ] || fail "not installed: ${f#"$DEST"}"
done
[ -x "$SHARE/pipelines/sequence.sh" ] || fail "installed sequence.sh is not executable"

# --- rpaths -----------------------------------------------------------------
runpath() { readelf -d "$1" | sed -n 's/.*(\(RPATH\|RUNPATH\)).*\[\(.*\)\]/\2/p'; }
case "$PLUGINS_DIR" in
  "$LIBDIR/gstreamer-1.0")
    [ "$(runpath "$PLUGINS/libgstaam.so")" = '$ORIGIN/..' ] \
      || fail "plugin rpath is '$(runpath "$PLUGINS/libgstaam.so")', expected '\$ORIGIN/..'" ;;
esac
case "$BINDIR:$LIBDIR" in
  /*|*:/*) ;;
  *) [ "$(runpath "$BIN/aam-track")" = "\$ORIGIN/../$LIBDIR" ] \
       || fail "aam-track rpath is '$(runpath "$BIN/aam-track")', expected '\$ORIGIN/../$LIBDIR'" ;;
esac
for f in "$PLUGINS/libgstaam.so" "$BIN"/aam-*; do
  runpath "$f" | grep -q "$BUILD" && fail "$f: rpath names the build dir: $(runpath "$f")"
done
loaded="$(ldd "$BIN/aam-track" | awk '$1 == "libgstaammeta-1.0.so.0" { print $3 }')"
[ -n "$loaded" ] && [ "$(realpath "$loaded")" = "$(realpath "$LIB/libgstaammeta-1.0.so.0")" ] \
  || fail "aam-track does not load the installed libgstaammeta: '$loaded'"

# --- the installed plugin, found through GST_PLUGIN_PATH only ---------------
inspect="$(GST_PLUGIN_PATH="$PLUGINS" gst-inspect-1.0 aamtrack 2>&1)" \
  || fail "gst-inspect-1.0 aamtrack with the installed plugin: $inspect"
grep -q "Filename *$PLUGINS/libgstaam.so" <<<"$inspect" || fail "aamtrack not loaded from $PLUGINS"
GST_PLUGIN_PATH="$PLUGINS" gst-inspect-1.0 aamoverlay >/dev/null 2>&1 || fail "aamoverlay not found"

# --- installed tools --------------------------------------------------------
"$BIN/aam-info" --help >/dev/null || fail "installed aam-info --help"
"$BIN/aam-track" --help >/dev/null || fail "installed aam-track --help"
[ ! -e "$BUILD/tools/annotate/aam-annotate" ] || "$BIN/aam-annotate" --help >/dev/null \
  || fail "installed aam-annotate --help"
# The shipped face model by its short name: the installed tool finds the
# installed <datadir>/aamtrack/models, relative to itself (staged by --destdir).
[ -f "$SHARE/models/face.aam" ] || fail "not installed: models/face.aam"
info="$("$BIN/aam-info" face 2>&1)" || fail "installed aam-info face: $info"
[ "$(head -n 1 <<<"$info")" = "$SHARE/models/face.aam" ] \
  || fail "installed aam-info face read '$(head -n 1 <<<"$info")', not $SHARE/models/face.aam"
grep -q "class face " <<<"$info" || fail "installed face model has no class 'face': $info"

# --- C against the installed .pc ---------------------------------------------
export PKG_CONFIG_PATH="$LIB/pkgconfig"
CC="${CC:-cc}"
# shellcheck disable=SC2046
"$CC" -o "$TMP/meta_reader" "$(dirname "$0")/meta_reader.c" \
  $(pkg-config --cflags --libs gstaammeta-1.0) -Wl,-rpath,"$LIB" \
  || fail "compiling against the installed gstaammeta-1.0.pc"
out="$("$TMP/meta_reader")" || fail "meta_reader (plain pkg-config): $out"
# --define-prefix: the package's own paths must stay right with a multiarch
# libdir (GStreamer's own .pc files are not ours: taken without it).
dp_lib="$(pkg-config --define-prefix --variable=libdir gstaammeta-1.0)"
dp_inc="$(pkg-config --define-prefix --variable=includedir gstaammeta-1.0)"
[ "$(realpath -m "$dp_lib")" = "$(realpath -m "$LIB")" ] \
  || fail "--define-prefix libdir is '$dp_lib', expected $LIB"
[ -f "$dp_inc/gstaammeta-1.0/gstaammeta.h" ] || fail "--define-prefix includedir '$dp_inc' has no gstaammeta-1.0/gstaammeta.h"
# Its own flags out of the full line (Debian's GStreamer .pc files turn
# into /usr/lib/include/... under --define-prefix: theirs are taken plain).
own=""
for f in $(pkg-config --define-prefix --cflags --libs gstaammeta-1.0); do
  case "$f" in -I"$DEST"/*|-L"$DEST"/*|-lgstaammeta-1.0) own+=" $f" ;; esac
done
case "$own" in *-I*-L*-lgstaammeta-1.0*) ;; *) fail "--define-prefix flags: '$own'" ;; esac
# shellcheck disable=SC2046,SC2086
"$CC" -o "$TMP/meta_reader_dp" "$(dirname "$0")/meta_reader.c" $own \
  $(pkg-config --cflags --libs gstreamer-1.0 gstreamer-video-1.0) -Wl,-rpath,"$dp_lib" \
  || fail "compiling with pkg-config --define-prefix"
"$TMP/meta_reader_dp" >/dev/null || fail "meta_reader (--define-prefix)"

# --- Python against the installed typelib -----------------------------------
TYPELIB_DIR="$LIB/girepository-1.0"
if [ "$GI_TEST" != "-" ]; then
  [ -f "$TYPELIB_DIR/GstAam-1.0.typelib" ] || fail "GstAam-1.0.typelib not installed in $TYPELIB_DIR"
  [ -f "$(under "$DATADIR")/gir-1.0/GstAam-1.0.gir" ] || fail "GstAam-1.0.gir not installed"
  # The typelib loads libgstaammeta-1.0.so.0 by name: a prefix that is not a
  # system library directory needs LD_LIBRARY_PATH for Python (no rpath).
  where="$(GI_TYPELIB_PATH="$TYPELIB_DIR" LD_LIBRARY_PATH="$LIB" /usr/bin/python3 -c '
import gi
gi.require_version("GstAam", "1.0")
from gi.repository import GstAam
print(gi.Repository.get_default().get_typelib_path("GstAam"))' 2>&1)" \
    || fail "import GstAam from the installed typelib: $where"
  case "$where" in "$TYPELIB_DIR"/*) ;; *) fail "GstAam came from '$where', not $TYPELIB_DIR" ;; esac
  GI_TYPELIB_PATH="$TYPELIB_DIR" LD_LIBRARY_PATH="$LIB" GST_PLUGIN_PATH="$PLUGINS" \
    AAM_TOOLS_DIR="$BIN" AAM_FIXTURE_DIR="$TMP/fixture" \
    /usr/bin/python3 "$GI_TEST" || fail "gi_fits_test.py against the installed tree"

  # --- an installed pipeline script: common.sh finds the installed plugin ---
  # (conclusive only when GStreamer alone does not find aamtrack)
  if GST_REGISTRY="$TMP/registry-none.bin" gst-inspect-1.0 aamtrack >/dev/null 2>&1; then
    echo "install_test: note: aamtrack is also installed system-wide" >&2
  fi
  # An absolute plugins_install_dir is written as such, outside the staging
  # dir: then the script is given the staged one.
  script_env=()
  case "$PLUGINS_DIR" in /*) script_env=(GST_PLUGIN_PATH="$PLUGINS") ;; esac
  env "${script_env[@]}" GST_REGISTRY="$TMP/registry-script.bin" VIDEO_SINK=fakesink \
    "$SHARE/pipelines/throughput.sh" "$TMP/fixture/cassette.aam" \
    "$TMP/fixture/synth/sequence/frame_%05d.png" >"$TMP/throughput.log" 2>&1 \
    || { cat "$TMP/throughput.log" >&2; fail "installed throughput.sh"; }
fi
echo "install_test: ok (installed into $DEST, prefix $PREFIX)"
