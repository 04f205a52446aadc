project('aamtrack', 'cpp', 'c',
  version : '0.1.0',
  license : 'LGPL-2.1-or-later',
  meson_version : '>= 1.0.0',
  default_options : ['cpp_std=c++20', 'buildtype=release', 'warning_level=2',
                     'b_ndebug=if-release'])

cxx = meson.get_compiler('cpp')
add_project_arguments(cxx.get_supported_arguments(['-Wno-deprecated-enum-enum-conversion',
  '-Wno-deprecated-anon-enum-enum-conversion', '-Wno-missing-field-initializers']),
  language : 'cpp')
if get_option('native_arch')
  add_project_arguments(cxx.get_supported_arguments(['-march=native']), language : ['c', 'cpp'])
endif

eigen_dep = dependency('eigen3', version : '>= 3.3')
opencv_dep = dependency('opencv4', version : '>= 4.2')
thread_dep = dependency('threads')

gst_dep = dependency('gstreamer-1.0', version : '>= 1.20', required : get_option('gstreamer'))
gstbase_dep = dependency('gstreamer-base-1.0', version : '>= 1.20', required : get_option('gstreamer'))
gstvideo_dep = dependency('gstreamer-video-1.0', version : '>= 1.20', required : get_option('gstreamer'))
gstapp_dep = dependency('gstreamer-app-1.0', version : '>= 1.20', required : get_option('gstreamer'))
gstcheck_dep = dependency('gstreamer-check-1.0', version : '>= 1.20', required : false)
gst_found = gst_dep.found() and gstbase_dep.found() and gstvideo_dep.found() and gstapp_dep.found()

# Installed layout: <prefix>/<bindir> tools, <prefix>/<libdir> libgstaammeta,
# <prefix>/<libdir>/gstreamer-1.0 the plugin (or plugins_install_dir),
# <prefix>/<datadir>/aamtrack/{pipelines,models}. The rpaths are
# $ORIGIN-relative, so the tree can be moved or staged with --destdir.
prefix = get_option('prefix')
libdir = get_option('libdir')
bindir = get_option('bindir')
plugins_install_dir = get_option('plugins_install_dir')
if plugins_install_dir == ''
  plugins_install_dir = libdir / 'gstreamer-1.0'
endif
if plugins_install_dir.startswith(prefix + '/')
  # (meson strings have no length(): the guard makes this strip the prefix)
  plugins_install_dir = plugins_install_dir.replace(prefix + '/', '')
endif
aam_data_install_dir = get_option('datadir') / 'aamtrack'
# Per installed directory (relative to the prefix), the '..' path from it
# back up to the prefix ('' for an absolute one: no relative path exists).
up_to_prefix = {}
foreach name, dir : {'bin' : bindir, 'plugins' : plugins_install_dir,
                     'pipelines' : aam_data_install_dir / 'pipelines'}
  up = ''
  if not dir.startswith('/')
    foreach c : dir.split('/')
      if c != '' and c != '.'
        up += up == '' ? '..' : '/..'
      endif
    endforeach
  endif
  up_to_prefix += {name : up}
endforeach
# '$ORIGIN/<path to the libdir>' for a binary installed in a relative dir;
# an absolute dir or libdir gets the absolute libdir.
relocatable = not libdir.startswith('/')
bin_install_rpath = relocatable and up_to_prefix['bin'] != '' \
  ? '$ORIGIN' / up_to_prefix['bin'] / libdir : prefix / libdir
if plugins_install_dir == libdir / 'gstreamer-1.0'
  plugin_install_rpath = '$ORIGIN/..'
else
  plugin_install_rpath = relocatable and up_to_prefix['plugins'] != '' \
    ? '$ORIGIN' / up_to_prefix['plugins'] / libdir : prefix / libdir
endif

subdir('libaam')
subdir('tools')
if gst_found
  subdir('gst')
  # `meson devenv -C build`: the uninstalled plugin (GI_TYPELIB_PATH for the
  # built GstAam typelib comes from the gnome module).
  devenv = environment()
  devenv.prepend('GST_PLUGIN_PATH', gst_plugin_build_dir)
  meson.add_devenv(devenv)
endif
subdir('pipelines')
subdir('models')
if get_option('tests').allowed()
  subdir('tests')
endif
if get_option('benchmarks').allowed()
  subdir('bench')
endif
if get_option('fuzzers')
  subdir('tests/fuzz')
endif
