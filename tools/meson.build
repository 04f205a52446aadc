fs = import('fs')
# Command-line tools: all printing, progress bars and pictures live here.
tool_names = ['aam-synth', 'aam-build', 'aam-info', 'aam-modes', 'aam-fit', 'aam-eval', 'aam-score']
# The mesh drawing shared with the GStreamer elements (OpenCV only).
mesh_drawing = static_library('mesh_drawing', 'mesh_drawing.cc',
  dependencies : [opencv_dep], pic : true)
mesh_drawing_dep = declare_dependency(link_with : mesh_drawing,
  include_directories : include_directories('.'), dependencies : [opencv_dep])
tool_common = static_library('tool_common', 'tool_common.cc',
  dependencies : [libaam_internal_dep, mesh_drawing_dep])
tool_common_dep = declare_dependency(link_with : tool_common,
  dependencies : [libaam_internal_dep, mesh_drawing_dep])
tool_exes = {}
foreach t : tool_names
  src = t.underscorify() + '.cc'
  if fs.exists(src)
    tool_exes += {t : executable(t, src, dependencies : tool_common_dep, install : true)}
  endif
endforeach
