# The GStreamer side: the GstAamFitMeta library (C, installed, with a
# pkg-config file), the "aam" plugin (aamtrack + aamoverlay) and aam-track.
gst_api_version = '1.0'

# --- libgstaammeta-1.0: what applications link to read the fits ------------
libm = meson.get_compiler('c').find_library('m', required : false)
gstaammeta_lib = shared_library('gstaammeta-' + gst_api_version, 'gstaammeta.c',
  dependencies : [gst_dep, gstvideo_dep, libm],
  version : meson.project_version(),
  soversion : '0',
  install : true)
install_headers('gstaammeta.h', subdir : 'gstaammeta-' + gst_api_version)
# The .pc is written from a template rather than by pkg.generate: its paths
# are relative to the file (pkgconfig.relocatable does that too) but libdir
# and includedir must not go through ${prefix}, which
# `pkg-config --define-prefix` replaces by a wrong guess for a multiarch
# libdir (<prefix>/lib instead of <prefix>, giving lib/lib/x86_64-linux-gnu).
pc_up = '${pcfiledir}/..'   # <libdir>/pkgconfig -> <libdir> -> ... -> prefix
foreach c : libdir.split('/')
  if c != '' and c != '.'
    pc_up += '/..'
  endif
endforeach
includedir = get_option('includedir')
pc_conf = configuration_data()
pc_conf.set('API', gst_api_version)
pc_conf.set('VERSION', meson.project_version())
if libdir.startswith('/')
  pc_conf.set('PC_PREFIX', prefix)
  pc_conf.set('PC_INCLUDEDIR', prefix / includedir)
else
  pc_conf.set('PC_PREFIX', pc_up)
  pc_conf.set('PC_INCLUDEDIR', includedir.startswith('/') ? includedir : pc_up + '/' + includedir)
endif
configure_file(input : 'gstaammeta.pc.in',
  output : 'gstaammeta-' + gst_api_version + '.pc',
  configuration : pc_conf,
  install_dir : libdir / 'pkgconfig')
gstaammeta_dep = declare_dependency(link_with : gstaammeta_lib,
  include_directories : include_directories('.'),
  dependencies : [gst_dep, gstvideo_dep])
meson.override_dependency('gstaammeta-' + gst_api_version, gstaammeta_dep)

# GObject-Introspection: GstAam-1.0.gir/.typelib, so Python
# (gi.require_version('GstAam', '1.0')) reads the metas too.
gir_found = false
gnome = import('gnome')
gir_dep = dependency('gobject-introspection-1.0', required : get_option('introspection'))
if gir_dep.found()
  gstaammeta_gir = gnome.generate_gir(gstaammeta_lib,
    sources : ['gstaammeta.h', 'gstaammeta.c'],
    namespace : 'GstAam',
    nsversion : gst_api_version,
    identifier_prefix : 'GstAam',
    symbol_prefix : ['gst_aam', 'gst'],
    includes : ['Gst-1.0'],
    header : 'gstaammeta.h',
    export_packages : 'gstaammeta-' + gst_api_version,
    # The scanner calls every *_get_type(); the meta API type needs an
    # initialised GStreamer (and must not read or write a registry).
    extra_args : ['--warn-all',
      '--add-init-section=extern void gst_init (gint *, gchar ***);' +
      'g_setenv ("GST_REGISTRY_DISABLE", "yes", TRUE);' +
      'g_setenv ("GST_PLUGIN_SYSTEM_PATH_1_0", "", TRUE);' +
      'g_setenv ("GST_PLUGIN_PATH_1_0", "", TRUE);' +
      'gst_init (NULL, NULL);'],
    install : true)
  gir_found = true
endif

# --- the elements, shared by the plugin and aam-track ----------------------
gst_package_args = [
  '-DPACKAGE="@0@"'.format(meson.project_name()),
  '-DGST_PACKAGE_NAME="@0@ (Active Appearance Model tracking)"'.format(meson.project_name()),
  '-DPACKAGE_VERSION="@0@"'.format(meson.project_version()),
  '-DGST_PACKAGE_ORIGIN="@0@"'.format(get_option('package_origin')),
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

# Installed into <prefix>/<libdir>/gstreamer-1.0 (or plugins_install_dir:
# point GST_PLUGIN_PATH there, or set it to GStreamer's own
# `pkg-config --variable=pluginsdir gstreamer-1.0`); runs uninstalled with
# GST_PLUGIN_PATH=<builddir>/gst (meson devenv sets it).
gstaam_plugin = shared_module('gstaam', 'plugin.cc',
  dependencies : [gstaam_elements_dep],
  cpp_args : gst_package_args,
  install : true,
  install_dir : plugins_install_dir,
  install_rpath : plugin_install_rpath)
gst_plugin_build_dir = meson.current_build_dir()

# --- aam-track: the elements embedded in a pipeline built in code ----------
aam_track_exe = executable('aam-track', '../tools/aam_track.cc', '../tools/aam_track_batch.cc',
  dependencies : [gstaam_elements_dep, tool_common_dep, gstapp_dep],
  install : true,
  install_rpath : bin_install_rpath)
