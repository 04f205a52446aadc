gtest_dep = dependency('gtest', main : false, required : get_option('tests'))
if not gtest_dep.found()
  subdir_done()
endif
data_dir = meson.project_source_root() / '..' / 'shared' / 'data'
test_env = environment()
test_env.set('AAM_DATA_DIR', data_dir)
test_env.set('AAM_BUILD_DIR', meson.project_build_root())
test_env.set('AAM_SOURCE_DIR', meson.project_source_root())

test_util = static_library('test_util', ['test_main.cc', 'test_util.cc', 'test_model_cache.cc'],
  dependencies : [libaam_internal_dep, libaam_synth_dep, gtest_dep])
test_util_dep = declare_dependency(link_with : test_util,
  dependencies : [libaam_internal_dep, libaam_synth_dep, gtest_dep])

# name : [timeout seconds, suite]
unit_tests = {
  'shape_test' : [60, 'core'],
  'annotation_io_test' : [60, 'core'],
  'image_io_test' : [60, 'core'],
  'training_set_test' : [60, 'core'],
  'procrustes_test' : [60, 'core'],
  'pca_test' : [60, 'core'],
  'triangulation_test' : [60, 'core'],
  'piecewise_affine_warp_test' : [60, 'core'],
  'texture_test' : [60, 'core'],
  'level_evaluator_test' : [60, 'core'],
  'pyramid_test' : [60, 'core'],
  'update_predictor_test' : [60, 'core'],
  'project_out_test' : [60, 'core'],
  'model_builder_test' : [300, 'core'],
  'model_io_test' : [120, 'core'],
  'synthetic_test' : [120, 'core'],
  'fitter_test' : [300, 'core'],
  'initialiser_test' : [600, 'core'],
  'tracker_test' : [600, 'core'],
  'occlusion_test' : [600, 'core'],
  'search_policy_test' : [300, 'core'],
  'kalman_test' : [60, 'core'],
  'reliability_test' : [120, 'core'],
  'imm_test' : [1200, 'realdata'],
  'talking_face_test' : [1200, 'realdata'],
  'tools_test' : [300, 'core'],
}
foreach name, spec : unit_tests
  srcs = [name + '.cc']
  if name in ['fitter_test', 'tracker_test', 'kalman_test', 'pyramid_test', 'search_policy_test']
    srcs += 'alloc_counter.cc'
  endif
  exe = executable(name, srcs, dependencies : test_util_dep)
  env = test_env
  depends = []
  if name == 'tools_test'
    env.set('AAM_TOOLS_DIR', meson.project_build_root() / 'tools')
    foreach tool_name, tool_exe : tool_exes
      depends += tool_exe
    endforeach
  endif
  test(name, exe, env : env, timeout : spec[0], suite : spec[1],
       is_parallel : true, depends : depends)
endforeach

# aam-annotate's proposals (tools/annotate) and its headless subcommands.
annotate_tests = {
  'annotate_proposer_test' : [300, 'core'],
  'annotate_headless_test' : [300, 'core'],
  'annotate_realdata_test' : [600, 'realdata'],
}
# The headless subcommands are run through the real aam-annotate when it is
# built (it needs GStreamer and libsoup), else through the test-only
# aam-annotate-headless that dispatches to the same functions.
annotate_tool = is_variable('aam_annotate') ? aam_annotate : aam_annotate_headless
foreach name, spec : annotate_tests
  env = test_env
  env.set('AAM_ANNOTATE_TOOL', annotate_tool.full_path())
  test(name, executable(name, name + '.cc', dependencies : [test_util_dep, annotate_lib_dep]),
       env : env, timeout : spec[0], suite : spec[1], is_parallel : true, depends : [annotate_tool])
endforeach

if gst_found
  subdir('gst')
  subdir('python')
  subdir('install')
  subdir('annotate')
endif
