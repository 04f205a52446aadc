# Python through the GstAam GObject-Introspection bindings: a real pipeline
# on synthetic data, meta vs bus message vs ground truth (gi_fits_test.py).
# Needs the typelib (introspection feature) and /usr/bin/python3 with gi and
# the GStreamer overrides (python3-gi, python3-gst-1.0).
python_gi = find_program('/usr/bin/python3', 'python3', required : false)
python_gi_ok = false
if not gir_found
  message('introspection disabled or unavailable: Python tests skipped')
elif not python_gi.found()
  message('no python3: Python tests skipped')
else
  r = run_command(python_gi, '-c',
    'import gi; gi.require_version("Gst", "1.0"); from gi.repository import Gst',
    check : false)
  python_gi_ok = r.returncode() == 0
  if not python_gi_ok
    message('@0@ cannot import gi / Gst (python3-gi, gir1.2-gstreamer-1.0): Python tests skipped'.format(python_gi.full_path()))
  endif
endif

if python_gi_ok
  python_test_env = environment()
  python_test_env.set('GST_PLUGIN_PATH', gst_plugin_build_dir)
  python_test_env.set('GST_REGISTRY', meson.current_build_dir() / 'registry.bin')
  python_test_env.set('GI_TYPELIB_PATH', gst_plugin_build_dir)
  # The typelib names libgstaammeta-1.0.so.0; uninstalled, the loader needs
  # to be told where it is.
  python_test_env.set('LD_LIBRARY_PATH', gst_plugin_build_dir)
  python_test_env.set('AAM_TOOLS_DIR', meson.project_build_root() / 'tools')
  test('gi_fits_test', python_gi, args : [files('gi_fits_test.py')],
    env : python_test_env, suite : 'python', timeout : 600, is_parallel : true,
    depends : [gstaam_plugin, gstaammeta_gir, tool_exes['aam-synth'],
               tool_exes['aam-build'], tool_exes['aam-info']])
endif
