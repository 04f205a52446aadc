# aam-annotate: the server over HTTP (annotate suite) and the page in
# headless Chromium through Selenium (browser suite; skips only when
# chromium or chromedriver is missing). /usr/bin/python3: Debian's
# python3-selenium, not a pyenv shim's.
if 'aam-annotate' in tool_exes
  python_annotate = find_program('/usr/bin/python3', required : false)
  if python_annotate.found()
    annotate_env = environment()
    annotate_env.set('AAM_TOOLS_DIR', meson.project_build_root() / 'tools' / 'annotate')
    annotate_env.set('AAM_DATA_DIR', data_dir)
    test('annotate_http_test', python_annotate, args : [files('annotate_http_test.py')],
      env : annotate_env, suite : 'annotate', timeout : 180, is_parallel : true,
      depends : [tool_exes['aam-annotate']])
    test('annotate_browser_test', python_annotate, args : [files('annotate_browser_test.py')],
      env : annotate_env, suite : 'browser', timeout : 240, is_parallel : true,
      depends : [tool_exes['aam-annotate']])
  endif
endif
