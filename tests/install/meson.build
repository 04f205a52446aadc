# The installed layout from the installed tree only (install_test.sh): a
# `meson install --no-rebuild --destdir` into the test's own temporary
# directory, so it runs in parallel with the others and never rebuilds.
meson_prog = find_program('meson', required : false)
readelf_prog = find_program('readelf', required : false)
if not meson_prog.found() or not readelf_prog.found()
  message('meson or readelf not found: install test skipped')
  subdir_done()
endif
install_test_deps = [gstaam_plugin, aam_track_exe, gstaammeta_lib]
foreach tool_name, tool_exe : tool_exes
  install_test_deps += tool_exe
endforeach
gi_test_arg = '-'
if python_gi_ok
  install_test_deps += gstaammeta_gir
  gi_test_arg = meson.project_source_root() / 'tests' / 'python' / 'gi_fits_test.py'
endif
test('install_test', find_program('install_test.sh'),
  args : [meson.project_build_root(), meson_prog.full_path(), prefix,
          bindir, libdir, get_option('datadir'), plugins_install_dir, gi_test_arg],
  suite : 'install', timeout : 900, is_parallel : true,
  depends : install_test_deps)

test('devenv_test', find_program('devenv_test.sh'),
  args : [meson.project_build_root(), meson_prog.full_path(), python_gi_ok ? '1' : '0'],
  suite : 'install', timeout : 120, is_parallel : true,
  depends : python_gi_ok ? [gstaam_plugin, gstaammeta_gir] : [gstaam_plugin])
