fs = import('fs')
libaam_sources = [
  'src/shape.cc',
  'src/annotation_io.cc',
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
  'src/update_predictor.cc',
  'src/project_out.cc',
  'src/fitter.cc',
  'src/initialiser.cc',
  'src/kalman.cc',
  'src/tracker.cc',
  'src/synthetic.cc',
]
# During bring-up some units may not exist yet.
libaam_existing = []
foreach s : libaam_sources
  if fs.exists(s)
    libaam_existing += s
  endif
endforeach

libaam_inc = include_directories('include')
libaam_private_inc = include_directories('src')
libaam = static_library('aam', libaam_existing,
  include_directories : [libaam_inc, libaam_private_inc],
  dependencies : [eigen_dep, opencv_dep, thread_dep],
  cpp_args : ['-DEIGEN_MPL2_ONLY'],
  pic : true)
libaam_dep = declare_dependency(link_with : libaam,
  include_directories : libaam_inc,
  dependencies : [eigen_dep, opencv_dep, thread_dep])
# For tests, tools and benchmarks that reach aam::internal.
libaam_internal_dep = declare_dependency(link_with : libaam,
  include_directories : [libaam_inc, libaam_private_inc],
  dependencies : [eigen_dep, opencv_dep, thread_dep])
