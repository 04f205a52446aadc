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

subdir('libaam')
subdir('tools')
if gst_found
  subdir('gst')
endif
if get_option('tests').allowed()
  subdir('tests')
endif
if get_option('benchmarks').allowed()
  subdir('bench')
endif
if get_option('fuzzers')
  subdir('tests/fuzz')
endif
