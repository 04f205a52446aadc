#!/usr/bin/env bash
# `meson devenv` gives the uninstalled plugin and typelib, as the README says:
# gst-inspect-1.0 finds aamtrack in <builddir>/gst and, with introspection,
# Python imports GstAam from the built typelib. Nothing else on the paths.
# Arguments: BUILD_DIR MESON WITH_GI(0|1)
set -euo pipefail
BUILD=$1 MESON=$2 WITH_GI=$3
fail() { echo "devenv_test: FAIL: $*" >&2; exit 1; }
TMP="$(mktemp -d "${TMPDIR:-/tmp}/aam-devenv-test.XXXXXX")"
trap 'rm -rf "$TMP"' EXIT
unset GST_PLUGIN_PATH GI_TYPELIB_PATH LD_LIBRARY_PATH
export GST_REGISTRY="$TMP/registry.bin"

out="$("$MESON" devenv -C "$BUILD" gst-inspect-1.0 aamtrack 2>&1)" \
  || fail "gst-inspect-1.0 aamtrack inside meson devenv: $out"
grep -q "Filename *$BUILD/gst/libgstaam.so" <<<"$out" \
  || fail "aamtrack not loaded from $BUILD/gst: $(grep Filename <<<"$out")"
if [ "$WITH_GI" = 1 ]; then
  where="$("$MESON" devenv -C "$BUILD" /usr/bin/python3 -c '
import gi
gi.require_version("GstAam", "1.0")
from gi.repository import GstAam
assert GstAam.fit_state_get_name(GstAam.FitState.LOST) == "lost"
print(gi.Repository.get_default().get_typelib_path("GstAam"))' 2>&1)" \
    || fail "import GstAam inside meson devenv: $where"
  [ "$where" = "$BUILD/gst/GstAam-1.0.typelib" ] || fail "GstAam came from '$where'"
fi
echo "devenv_test: ok"
