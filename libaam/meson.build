libaam_sources = files(
  'src/shape.cc',
  'src/annotation_io.cc',
  'src/image_io.cc',
  'src/training_set.cc',
  'src/procrustes.cc',
  'src/pca.cc',
  'src/triangulation.cc',
  'src/piecewise_affine_warp.cc',
  'src/texture.cc',
  'src/level_evaluator.cc',
  'src/pyramid.cc',
  'src/model.cc',
  'src/model_builder.cc',
  'src/model_io.cc',
  'src/model_path.cc',
  'src/update_predictor.cc',
  'src/project_out.cc',
  'src/fitter.cc',
  'src/background_search.cc',
  'src/initialiser.cc',
  'src/kalman.cc',
  'src/tracker.cc',
)

libaam_inc = include_directories('include')
libaam_private_inc = include_directories('src')
libaam = static_library('aam', libaam_sources,
  include_directories : [libaam_inc, libaam_private_inc],
  dependencies : [eigen_dep, opencv_dep, thread_dep],
  cpp_args : ['-DEIGEN_MPL2_ONLY',
    '-DAAM_SOURCE_MODELS_DIR="@0@"'.format(meson.project_source_root() / 'models'),
    '-DAAM_BUILD_ROOT="@0@"'.format(meson.project_build_root()),
    '-DAAM_DATA_MODELS_SUBDIR="@0@"'.format(aam_data_install_dir / 'models'),
    '-DAAM_INSTALLED_MODELS_DIR="@0@"'.format(prefix / aam_data_install_dir / 'models')],
  pic : true)
# What applications, the tools and the plugin use: the public API only.
libaam_dep = declare_dependency(link_with : libaam,
  include_directories : libaam_inc,
  dependencies : [eigen_dep, opencv_dep, thread_dep])
# For the unit tests and benchmarks that reach aam::internal.
libaam_internal_dep = declare_dependency(link_with : libaam,
  include_directories : [libaam_inc, libaam_private_inc],
  dependencies : [eigen_dep, opencv_dep, thread_dep])

# The synthetic cassette data of the paper's experiment: for aam-synth, the
# tests and the benchmarks, never linked into applications.
libaam_synth = static_library('aam_synth', files('synth/synthetic.cc'),
  dependencies : [libaam_dep],
  pic : true)
libaam_synth_dep = declare_dependency(link_with : libaam_synth,
  include_directories : include_directories('synth'),
  dependencies : [libaam_dep])
