# libFuzzer targets: CC=clang CXX=clang++ meson setup build-fuzz -Dfuzzers=true
# (tools/run-fuzzers.sh does it all). The libaam sources the readers need
# are compiled here again with the sanitizers, so that the code under test is
# instrumented, not just the harness.
if meson.get_compiler('cpp').get_id() != 'clang'
  error('-Dfuzzers=true needs clang: CC=clang CXX=clang++ meson setup build-fuzz -Dfuzzers=true')
endif

fuzz_sanitizers = ['-fsanitize=address,undefined', '-fno-sanitize-recover=undefined',
                   '-fno-omit-frame-pointer', '-g']
fuzz_aam = static_library('aam_fuzz',
  files('../../libaam/src/annotation_io.cc', '../../libaam/src/model_io.cc',
        '../../libaam/src/model.cc', '../../libaam/src/shape.cc',
        '../../libaam/src/piecewise_affine_warp.cc'),
  include_directories : [libaam_inc, libaam_private_inc],
  dependencies : [eigen_dep, opencv_dep],
  cpp_args : fuzz_sanitizers + ['-fsanitize=fuzzer-no-link', '-DEIGEN_MPL2_ONLY'])

foreach name : ['fuzz_asf', 'fuzz_pts', 'fuzz_model']
  executable(name, name + '.cc',
    include_directories : [libaam_inc, libaam_private_inc],
    dependencies : [eigen_dep, opencv_dep],
    link_with : fuzz_aam,
    cpp_args : fuzz_sanitizers + ['-fsanitize=fuzzer', '-DEIGEN_MPL2_ONLY'],
    link_args : fuzz_sanitizers + ['-fsanitize=fuzzer'])
endforeach

# The structure-aware model target also runs the per-frame code on every
# model Load accepts, so it links the fitter and what it uses, instrumented.
fuzz_aam_fit = static_library('aam_fuzz_fit',
  files('../../libaam/src/model_io.cc', '../../libaam/src/model.cc', '../../libaam/src/shape.cc',
        '../../libaam/src/procrustes.cc', '../../libaam/src/piecewise_affine_warp.cc',
        '../../libaam/src/texture.cc', '../../libaam/src/level_evaluator.cc', '../../libaam/src/pyramid.cc',
        '../../libaam/src/project_out.cc', '../../libaam/src/fitter.cc', '../../libaam/src/initialiser.cc'),
  include_directories : [libaam_inc, libaam_private_inc],
  dependencies : [eigen_dep, opencv_dep, thread_dep],
  cpp_args : fuzz_sanitizers + ['-fsanitize=fuzzer-no-link', '-DEIGEN_MPL2_ONLY'])
executable('fuzz_model_fields', 'fuzz_model_fields.cc',
  include_directories : [libaam_inc, libaam_private_inc],
  dependencies : [eigen_dep, opencv_dep, thread_dep],
  link_with : fuzz_aam_fit,
  cpp_args : fuzz_sanitizers + ['-fsanitize=fuzzer', '-DEIGEN_MPL2_ONLY'],
  link_args : fuzz_sanitizers + ['-fsanitize=fuzzer'])
