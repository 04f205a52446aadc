# The annotation-effort benchmark of aam-annotate (a plain program, real data).
executable('bench_annotation_effort', 'annotation_effort.cc', dependencies : annotate_lib_dep)
# dlib as a peer on the talking face (a plain program, real data); built
# when Debian's libdlib-dev is installed (tools/setup-deps.sh installs it).
dlib_dep = dependency('dlib-1', required : false)
if dlib_dep.found()
  executable('bench_dlib', 'bench_dlib.cc', dependencies : [libaam_dep, opencv_dep, dlib_dep])
else
  message('bench_dlib: dlib (libdlib-dev) not found; the dlib peer benchmark is not built')
endif
# Occlusion and lighting over many seeds (a plain program, synthetic data).
executable('bench_occlusion_seeds', 'occlusion_seeds.cc', dependencies : [libaam_dep, libaam_synth_dep, thread_dep])
benchmark_dep = dependency('benchmark', required : get_option('benchmarks'))
if not benchmark_dep.found()
  subdir_done()
endif
foreach b : ['bench_tracking', 'bench_build', 'bench_facemark']
  executable(b, b + '.cc', dependencies : [libaam_internal_dep, libaam_synth_dep, benchmark_dep])
endforeach
# Live streams through aamtrack (plain executable; see bench/live.sh).
if is_variable('gstaammeta_dep')
  executable('bench_live', 'bench_live.cc',
    dependencies : [gstaammeta_dep, gstvideo_dep, gstapp_dep, opencv_dep])
endif
# aamoverlay per format, through the plugin on GST_PLUGIN_PATH.
if gstcheck_dep.found() and is_variable('gstaammeta_dep')
  executable('bench_overlay', 'bench_overlay.cc',
    dependencies : [gstaammeta_dep, gstcheck_dep, gstvideo_dep, benchmark_dep])
endif
