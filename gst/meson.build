# The GStreamer side: the GstAamFitMeta library (C, installed, with a
# pkg-config file), the "aam" plugin (aamtrack + aamoverlay) and aam-track.
pkg = import('pkgconfig')
gst_api_version = '1.0'

# --- libgstaammeta-1.0: what applications link to read the fits ------------
libm = meson.get_compiler('c').find_library('m', required : false)
gstaammeta_lib = shared_library('gstaammeta-' + gst_api_version, 'gstaammeta.c',
  dependencies : [gst_dep, gstvideo_dep, libm],
  version : meson.project_version(),
  soversion : '0',
  install : true)
install_headers('gstaammeta.h', subdir : 'gstaammeta-' + gst_api_version)
pkg.generate(gstaammeta_lib,
  name : 'gstaammeta-' + gst_api_version,
  filebase : 'gstaammeta-' + gst_api_version,
  description : 'GstAamFitMeta: Active Appearance Model fits attached to video buffers by aamtrack',
  subdirs : 'gstaammeta-' + gst_api_version,
  requires : ['gstreamer-' + gst_api_version, 'gstreamer-video-' + gst_api_version])
gstaammeta_dep = declare_dependency(link_with : gstaammeta_lib,
  include_directories : include_directories('.'),
  dependencies : [gst_dep, gstvideo_dep])
meson.override_dependency('gstaammeta-' + gst_api_version, gstaammeta_dep)

# --- the elements, shared by the plugin and aam-track ----------------------
gst_package_args = [
  '-DPACKAGE="@0@"'.format(meson.project_name()),
  '-DGST_PACKAGE_NAME="@0@ (Active Appearance Model tracking)"'.format(meson.project_name()),
  '-DPACKAGE_VERSION="@0@"'.format(meson.project_version()),
  '-DGST_PACKAGE_ORIGIN="https://example.invalid/aamtrack"',
]
# gstaamtrack.cc is the GObject part; aam_track_glue (settings and stream
# state), aam_frame_input (format -> tracker image) and aam_fit_serialise
# (fits -> metas, structures, JSON) are the units it calls.
gstaam_elements = static_library('gstaamelements',
  ['gstaamtrack.cc', 'aam_track_glue.cc', 'aam_frame_input.cc',
   'aam_fit_serialise.cc', 'gstaamoverlay.cc', 'gstaamdraw.cc'],
  dependencies : [libaam_dep, gstaammeta_dep, gst_dep, gstbase_dep, gstvideo_dep,
                  mesh_drawing_dep],
  pic : true)
gstaam_elements_dep = declare_dependency(link_with : gstaam_elements,
  include_directories : include_directories('.'),
  dependencies : [libaam_dep, gstaammeta_dep, gst_dep, gstbase_dep, gstvideo_dep,
                  mesh_drawing_dep])

# Installed into GStreamer's own plugin directory; runs uninstalled with
# GST_PLUGIN_PATH=<builddir>/gst.
gst_plugins_dir = gst_dep.get_variable('pluginsdir')
gstaam_plugin = shared_module('gstaam', 'plugin.cc',
  dependencies : [gstaam_elements_dep],
  cpp_args : gst_package_args,
  install : true,
  install_dir : gst_plugins_dir)
gst_plugin_build_dir = meson.current_build_dir()

# --- aam-track: the elements embedded in a pipeline built in code ----------
aam_track_exe = executable('aam-track', '../tools/aam_track.cc', '../tools/aam_track_batch.cc',
  dependencies : [gstaam_elements_dep, tool_common_dep, gstapp_dep],
  install : true)
