benchmark_dep = dependency('benchmark', required : get_option('benchmarks'))
if not benchmark_dep.found()
  subdir_done()
endif
foreach b : ['bench_tracking', 'bench_build', 'bench_facemark']
  executable(b, b + '.cc', dependencies : [libaam_internal_dep, libaam_synth_dep, benchmark_dep])
endforeach
