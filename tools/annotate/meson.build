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
# The web application (libsoup-3.0 server, page embedded by embed_web.py)
# and the aam-annotate executable; frames of videos come through GStreamer.
soup_dep = dependency('libsoup-3.0', required : false)
json_dep = dependency('nlohmann_json', required : false)
if gst_found and soup_dep.found() and json_dep.found()
  web_files = files('web/index.html', 'web/app.js', 'web/style.css')
  web_assets = custom_target('web_assets', input : web_files, output : 'web_assets.cc',
    command : [import('python').find_installation(), files('embed_web.py'), '@OUTPUT@', '@INPUT@'])
  aam_annotate = executable('aam-annotate',
    ['../aam_annotate.cc', 'server.cc', 'folder.cc', 'frames.cc', web_assets],
    dependencies : [annotate_lib_dep, soup_dep, json_dep, gst_dep, gstapp_dep, gstvideo_dep],
    install : true, install_rpath : bin_install_rpath)
  tool_exes += {'aam-annotate' : aam_annotate}
else
  message('aam-annotate not built: it needs GStreamer, libsoup-3.0-dev and nlohmann-json3-dev')
endif
