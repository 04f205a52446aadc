# GStreamer tests: GoogleTest + GstHarness (gstreamer-check-1.0). Hermetic:
# the plugin comes from this build (GST_PLUGIN_PATH) and the registry lives
# in the build dir (GST_REGISTRY), never in ~/.cache.
gstapp_dep = dependency('gstreamer-app-1.0', version : '>= 1.20', required : false)
if not gstcheck_dep.found() or not gstapp_dep.found()
  message('gstreamer-check-1.0 or gstreamer-app-1.0 missing: GStreamer tests skipped')
  subdir_done()
endif

test_env.set('GST_PLUGIN_PATH', gst_plugin_build_dir)
test_env.set('GST_REGISTRY', meson.current_build_dir() / 'registry.bin')
test_env.set('AAM_TRACK', aam_track_exe.full_path())
test_env.set('AAM_PIPELINES_DIR', meson.project_source_root() / 'pipelines')
test_env.set('GST_PLUGIN_BUILD_DIR', gst_plugin_build_dir)

tests_inc = include_directories('..')
gst_test_util = static_library('gst_test_util', 'gst_test_util.cc',
  include_directories : tests_inc,
  dependencies : [test_util_dep, gstaammeta_dep, gstcheck_dep, gstvideo_dep])
gst_test_util_dep = declare_dependency(link_with : gst_test_util,
  include_directories : tests_inc,
  dependencies : [test_util_dep, gstaammeta_dep, gstcheck_dep, gstvideo_dep,
                  gstapp_dep])

# name : timeout in seconds
gst_tests = {
  'gst_aammeta_test' : 120,
  'gst_aamoverlay_test' : 120,
  'gst_aamtrack_test' : 1200,
  'gst_pipelines_test' : 1200,
  'aam_track_test' : 1800,
  'aam_track_batch_test' : 1200,
  'gst_reliability_test' : 300,
  'gst_search_test' : 300,
}
foreach name, timeout : gst_tests
  srcs = [name + '.cc']
  if name == 'gst_aamoverlay_test'
    srcs += '../alloc_counter.cc'
  endif
  exe = executable(name, srcs, dependencies : gst_test_util_dep,
    cpp_args : ['-DAAM_EXPECTED_ORIGIN="@0@"'.format(get_option('package_origin'))])
  test(name, exe, env : test_env, timeout : timeout, suite : 'gst',
       depends : [gstaam_plugin, aam_track_exe], is_parallel : true)
endforeach

# GNU parallel over ssh to a private sshd on this machine
# (pipelines/batch_parallel.sh); exit 77 = skipped when sshd cannot start.
parallel_env = test_env
parallel_env.set('AAM_SYNTH', tool_exes['aam-synth'].full_path())
parallel_env.set('AAM_BUILD', tool_exes['aam-build'].full_path())
test('batch_parallel_test', find_program('../batch_parallel_test.sh'),
     env : parallel_env, timeout : 600, suite : 'gst',
     depends : [aam_track_exe, tool_exes['aam-synth'], tool_exes['aam-build']])
