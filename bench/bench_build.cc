// Model building speed (issue "Performance", item 4).
//
//   AAM_DATA_DIR=../shared/data build/bench/bench_build
//
// Builds the synthetic cassette model (always) and the IMM face model from
// all 180 images (skipped when ../shared/data is absent), with each predictor.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>

#include "aam/model_builder.h"
#include "synthetic.h"

namespace {

void BM_BuildCassette(benchmark::State& state) {
  aam::TrainingSet ts;
  for (auto& v : aam::synth::RenderCassetteTrainingSet({})) ts.samples.push_back({"view", v.image, v.points});
  aam::BuildOptions o;
  o.predictor = state.range(0) ? aam::Predictor::kRegression : aam::Predictor::kJacobian;
  for (auto _ : state) benchmark::DoNotOptimize(aam::BuildModel(ts, o).num_points());
}
BENCHMARK(BM_BuildCassette)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_BuildImm180(benchmark::State& state) {
  const char* env = std::getenv("AAM_DATA_DIR");
  const std::string dir = std::string(env ? env : "../shared/data") + "/imm_face_db";
  if (!std::filesystem::is_directory(dir)) {
    state.SkipWithError("../shared/data is absent (set AAM_DATA_DIR)");
    return;
  }
  const aam::TrainingSet ts = aam::LoadTrainingSet({dir});
  aam::BuildOptions o;
  o.levels = 3;
  o.reference_scale = 0.5;
  o.shape_variance = 0.95;  // README: the IMM faces keep the paper's fraction
  o.combined_variance = 0.8;
  o.texture_variance = 0.6;
  o.predictor = state.range(0) ? aam::Predictor::kRegression : aam::Predictor::kJacobian;
  for (auto _ : state) benchmark::DoNotOptimize(aam::BuildModel(ts, o).num_points());
}
BENCHMARK(BM_BuildImm180)->Arg(0)->Arg(1)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
