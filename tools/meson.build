# Command-line tools: all printing, progress bars and pictures live here.
# They use libaam's public API only; aam-synth and aam-eval also the
# synthetic data library.
# The mesh drawing shared with the GStreamer elements (OpenCV only).
mesh_drawing = static_library('mesh_drawing', 'mesh_drawing.cc',
  dependencies : [opencv_dep], pic : true)
mesh_drawing_dep = declare_dependency(link_with : mesh_drawing,
  include_directories : include_directories('.'), dependencies : [opencv_dep])
tool_common = static_library('tool_common', 'tool_common.cc',
  dependencies : [libaam_dep, mesh_drawing_dep])
tool_common_dep = declare_dependency(link_with : tool_common,
  dependencies : [libaam_dep, mesh_drawing_dep])
tool_exes = {}
foreach t : ['aam-synth', 'aam-build', 'aam-info', 'aam-modes', 'aam-fit', 'aam-eval', 'aam-score']
  deps = [tool_common_dep]
  if t in ['aam-synth', 'aam-eval']
    deps += libaam_synth_dep
  endif
  tool_exes += {t : executable(t, t.underscorify() + '.cc', dependencies : deps, install : true,
    install_rpath : bin_install_rpath)}
endforeach
subdir('annotate')
