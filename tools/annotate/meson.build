# aam-annotate's proposals and headless subcommands (the web server and
# the aam-annotate executable build on annotate_lib).
annotate_lib = static_library('annotate_lib', ['proposer.cc', 'headless.cc'],
  dependencies : [tool_common_dep, opencv_dep])
annotate_lib_dep = declare_dependency(link_with : annotate_lib,
  include_directories : include_directories('.'), dependencies : [tool_common_dep, opencv_dep])
# The subcommands alone, for the tests and the annotation-effort benchmark
# (not installed; aam-annotate dispatches to the same functions).
aam_annotate_headless = executable('aam-annotate-headless', 'aam_annotate_headless.cc',
  dependencies : annotate_lib_dep)
