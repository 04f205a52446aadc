// Tracking and initialisation speed (issue "Performance").
//
//   build/bench/bench_tracking --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//
// Per-frame tracking (3 iterations per level, 2 levels) of the synthetic
// cassette at QCIF, with the image-pyramid build alone as the in-run
// baseline; Algorithm 1 over a whole QCIF frame (1 and 2 threads); a face
// model built from the IMM images tracked on 640x480 frames, and the
// talking-face model on its 720x576 video; the IMM fit from a box and the
// whole-image search of the README's face model and of a model built with
// no options (all skipped when ../shared/data is absent).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <random>

#include <opencv2/imgcodecs.hpp>

#include "aam/annotation_io.h"
#include "aam/initialiser.h"
#include "aam/model_builder.h"
#include "aam/tracker.h"
#include "synthetic.h"

namespace {

const aam::Model& Cassette() {
  static std::unique_ptr<aam::Model> model;
  if (!model) {
    aam::synth::CassetteOptions so;
    aam::TrainingSet ts;
    for (auto& v : aam::synth::RenderCassetteTrainingSet(so)) ts.samples.push_back({"view", v.image, v.points});
    model = std::make_unique<aam::Model>(aam::BuildModel(ts, aam::BuildOptions{}));
  }
  return *model;
}

const std::vector<aam::synth::SyntheticImage>& Frames() {
  static std::vector<aam::synth::SyntheticImage> frames;
  if (frames.empty())
    for (int i = 0; i < 300; ++i) frames.push_back(aam::synth::RenderCassetteFrame({}, i));
  return frames;
}

void BM_PyramidQcif(benchmark::State& state) {
  const auto& frames = Frames();
  aam::ImagePyramid pyr;
  size_t i = 0;
  for (auto _ : state) {
    pyr.Build(frames[i++ % frames.size()].image, 2, 1);
    benchmark::DoNotOptimize(pyr.level(1).data);
  }
}
BENCHMARK(BM_PyramidQcif);

// Arg (here and for the face): 0 = without the project-out stage, under L2
// (the paper's tracker, the baseline), 1 = the tracker's defaults under L2
// (with the stage), 3 = the tracker's defaults (the occlusion-robust norm,
// ErrorNorm::kRobust).
aam::TrackerOptions TrackerOptionsFor(int64_t arg) {
  aam::TrackerOptions to;
  if (arg == 0) to.fit.refine_iterations = 0;
  if (arg == 0 || arg == 1) to.fit.norm = aam::ErrorNorm::kL2;
  if (arg == 3) to.fit.norm = aam::ErrorNorm::kRobust;
  return to;
}

void BM_TrackCassetteQcif(benchmark::State& state) {
  const auto& frames = Frames();
  aam::Tracker tracker(Cassette(), TrackerOptionsFor(state.range(0)));
  tracker.Process(frames[0].image);
  size_t i = 1;
  for (auto _ : state) {
    const auto& objs = tracker.Process(frames[i].image);
    benchmark::DoNotOptimize(objs.data());
    i = i + 1 < frames.size() ? i + 1 : 1;
    if (i == 1) {
      state.PauseTiming();
      tracker.Reset();
      tracker.Process(frames[0].image);
      state.ResumeTiming();
    }
  }
  state.counters["fps"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_TrackCassetteQcif)->Arg(0)->Arg(1)->Arg(3);

void BM_InitialiseQcif(benchmark::State& state) {
  const auto& frames = Frames();
  aam::InitOptions io;
  io.threads = static_cast<int>(state.range(0));
  aam::Initialiser init(Cassette(), io);
  aam::ImagePyramid pyr;
  size_t i = 0;
  for (auto _ : state) {
    state.PauseTiming();
    pyr.Build(frames[(i += 37) % frames.size()].image, 2, 1);
    state.ResumeTiming();
    benchmark::DoNotOptimize(init.Detect(pyr));
  }
}
BENCHMARK(BM_InitialiseQcif)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

std::string DataDir() {
  const char* env = std::getenv("AAM_DATA_DIR");
  std::string dir = env ? env : "../shared/data";
  return std::filesystem::is_directory(dir + "/imm_face_db") ? dir : "";
}

// A model of IMM persons 01-24: the README's face settings, or (defaults)
// aam-build's defaults, no options.
const aam::Model* Face(bool defaults = false) {
  static std::unique_ptr<aam::Model> models[2];
  static bool tried[2] = {false, false};
  if (!tried[defaults]) {
    tried[defaults] = true;
    const std::string dir = DataDir();
    if (dir.empty()) return nullptr;
    std::vector<std::string> train;
    for (auto& e : std::filesystem::directory_iterator(dir + "/imm_face_db"))
      if (e.path().extension() == ".jpg" && std::stoi(e.path().filename().string().substr(0, 2)) <= 24)
        train.push_back(e.path().string());
    std::sort(train.begin(), train.end());
    aam::BuildOptions bo;
    if (!defaults) {
      bo.levels = 3;
      bo.reference_scale = 0.5;
      bo.shape_variance = 0.95;  // README: the IMM faces keep the paper's fraction
      bo.combined_variance = 0.8;
      bo.texture_variance = 0.6;
    }
    models[defaults] = std::make_unique<aam::Model>(aam::BuildModel(aam::LoadTrainingSet(train), bo));
  }
  return models[defaults].get();
}

// The IMM test persons 25-30, as pyramids of `model`'s levels.
std::vector<aam::ImagePyramid> ImmTestPyramids(const aam::Model& model, aam::TrainingSet* test) {
  std::vector<std::string> names;
  for (auto& e : std::filesystem::directory_iterator(DataDir() + "/imm_face_db"))
    if (e.path().extension() == ".jpg" && std::stoi(e.path().filename().string().substr(0, 2)) >= 25)
      names.push_back(e.path().string());
  std::sort(names.begin(), names.end());
  *test = aam::LoadTrainingSet(names);
  std::vector<aam::ImagePyramid> pyramids(test->samples.size());
  for (size_t i = 0; i < test->samples.size(); ++i)
    pyramids[i].Build(test->samples[i].image, model.num_levels(), model.channels());
  return pyramids;
}

void BM_TrackFace640x480(benchmark::State& state) {
  const aam::Model* model = Face();
  if (!model) {
    state.SkipWithError("../shared/data is absent (set AAM_DATA_DIR)");
    return;
  }
  aam::TrainingSet test = aam::LoadTrainingSet({DataDir() + "/imm_face_db/25-1m.jpg"});
  aam::Tracker tracker(*model);
  // Start from the annotation and keep tracking the same frame: the cost of
  // a steady-state frame (3 iterations per level, 3 levels).
  aam::FitState start = aam::StartFromShape(*model, test.samples[0].points);
  tracker.set_options(TrackerOptionsFor(state.range(0)));
  std::vector<aam::Box> prior = {aam::BoundingBox(test.samples[0].points)};
  tracker.Process(test.samples[0].image, prior);
  (void)start;
  for (auto _ : state) benchmark::DoNotOptimize(tracker.Process(test.samples[0].image).data());
}
BENCHMARK(BM_TrackFace640x480)->Arg(0)->Arg(1)->Arg(3);

// Algorithm 1 over a whole 640x480 IMM image with the face model (no prior).
void BM_InitialiseFace640x480(benchmark::State& state) {
  const aam::Model* model = Face();
  if (!model) {
    state.SkipWithError("../shared/data is absent (set AAM_DATA_DIR)");
    return;
  }
  aam::TrainingSet test = aam::LoadTrainingSet({DataDir() + "/imm_face_db/25-1m.jpg"});
  aam::InitOptions io;
  io.threads = static_cast<int>(state.range(0));
  const aam::Initialiser init(*model, io);
  aam::ImagePyramid pyramid;
  pyramid.Build(test.samples[0].image, model->num_levels(), model->channels());
  for (auto _ : state) benchmark::DoNotOptimize(init.Detect(pyramid));
}
BENCHMARK(BM_InitialiseFace640x480)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

// A fit from a +-10 % box on the IMM test persons 25-30 (the box search,
// Algorithm 1 narrowed to the box, then the project-out stage), cycling
// over the 36 images with fixed boxes. stage: 0 = none (the baseline),
// 1 = the inverse-compositional stage alone (20 iterations), 2 = the same
// and 4 polish steps (FitOptions::refine_polish_iterations, the default),
// 3 = the stage by finite differences (20 iterations); all with the
// README's prior 100. threads: the box search's (the stage runs on one).
void BM_FitImmFromBox(benchmark::State& state) {
  const aam::Model* model = Face();
  if (!model) {
    state.SkipWithError("../shared/data is absent (set AAM_DATA_DIR)");
    return;
  }
  aam::TrainingSet test;
  const std::vector<aam::ImagePyramid> pyramids = ImmTestPyramids(*model, &test);
  std::vector<aam::SearchArea> areas(test.samples.size());
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  for (size_t i = 0; i < test.samples.size(); ++i) {
    const aam::Box gt = aam::BoundingBox(test.samples[i].points);
    const double dx = u(rng), dy = u(rng), ds = u(rng);
    const double w = gt.width * (1 + ds), h = gt.height * (1 + ds);
    areas[i].region = {gt.x + 0.5 * gt.width + dx * gt.width - 0.5 * w,
                       gt.y + 0.5 * gt.height + dy * gt.height - 0.5 * h, w, h};
  }
  aam::FitOptions fo;
  if (state.range(0) > 0) {
    fo.refine_iterations = 20;
    fo.refine_shape_prior = 100;
  }
  fo.refine_polish_iterations = state.range(0) == 2 ? 4 : 0;
  if (state.range(0) == 3) fo.refine_method = aam::FitOptions::RefineMethod::kFiniteDifference;
  aam::InitOptions io;
  io.threads = static_cast<int>(state.range(1));
  const aam::Initialiser init(*model, io, fo);
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(init.Detect(pyramids[i], areas[i]));
    i = i + 1 < pyramids.size() ? i + 1 : 0;
  }
}
BENCHMARK(BM_FitImmFromBox)
    ->ArgsProduct({{0, 1, 2, 3}, {1, 2}})
    ->ArgNames({"stage", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Algorithm 1 over the whole 640x480 image, no box, with aam-fit's default
// project-out stage (what `aam-fit --model M IMAGE` runs), cycling over the
// 36 images of the IMM test persons 25-30. model: 0 = the README's face
// settings (the baseline), 1 = aam-build's defaults (issue 13: <= 100 ms).
void BM_AutoSearchImm(benchmark::State& state) {
  const aam::Model* model = Face(state.range(0) == 1);
  if (!model) {
    state.SkipWithError("../shared/data is absent (set AAM_DATA_DIR)");
    return;
  }
  aam::TrainingSet test;
  const std::vector<aam::ImagePyramid> pyramids = ImmTestPyramids(*model, &test);
  aam::FitOptions fo;
  fo.refine_iterations = 20;
  fo.refine_shape_prior = 100;
  aam::InitOptions io;
  io.threads = static_cast<int>(state.range(1));
  const aam::Initialiser init(*model, io, fo);
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(init.Detect(pyramids[i]));
    i = i + 1 < pyramids.size() ? i + 1 : 0;
  }
}
BENCHMARK(BM_AutoSearchImm)
    ->ArgsProduct({{0, 1}, {1, 2}})
    ->ArgNames({"model", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The FGNet talking face: a person-specific model from frames 0, 10, ..., 90
// (as `aam-eval talking`), tracking frames 100..199 forwards then backwards
// (no jump) at 720x576. Arg: 0 = without the project-out stage (the
// paper's tracker, the baseline), 1 = with it (a 3-iteration stage,
// inverse compositional), 2 = the same stage by finite differences, all
// under L2; 3 = the tracker's defaults (1 under the occlusion-robust norm);
// 4 = the defaults with no retry of a rejected step (FitOptions::
// step_halvings 0, README "Speed"; not the default).
void BM_TrackTalking720x576(benchmark::State& state) {
  const char* env = std::getenv("AAM_DATA_DIR");
  const std::string dir = std::string(env ? env : "../shared/data") + "/talking_face";
  if (!std::filesystem::is_directory(dir + "/images")) {
    state.SkipWithError("../shared/data/talking_face is absent (set AAM_DATA_DIR)");
    return;
  }
  auto sample = [&](int i) {
    char name[32];
    std::snprintf(name, sizeof(name), "franck_%05d", i);
    aam::TrainingSample s;
    s.name = dir + "/images/" + name + ".jpg";
    s.image = cv::imread(s.name, cv::IMREAD_GRAYSCALE);
    s.points = aam::ReadPts(dir + "/points/" + name + ".pts").points;
    return s;
  };
  aam::TrainingSet train;
  for (int i = 0; i <= 90; i += 10) train.samples.push_back(sample(i));
  const aam::Model model = aam::BuildModel(train, aam::BuildOptions{});  // issue 13: the default build
  std::vector<cv::Mat> frames;
  for (int i = 100; i < 200; ++i) frames.push_back(sample(i).image);
  for (int i = 198; i > 100; --i) frames.push_back(frames[static_cast<size_t>(i - 100)]);
  aam::TrackerOptions to;
  if (state.range(0) == 0) to.fit.refine_iterations = 0;
  if (state.range(0) == 2) to.fit.refine_method = aam::FitOptions::RefineMethod::kFiniteDifference;
  to.fit.norm = state.range(0) >= 3 ? aam::ErrorNorm::kRobust : aam::ErrorNorm::kL2;
  if (state.range(0) == 4) to.fit.step_halvings = 0;
  aam::Tracker tracker(model, to);
  tracker.Process(frames[0]);  // Algorithm 1 over the first frame
  size_t i = 1;
  for (auto _ : state) {
    benchmark::DoNotOptimize(tracker.Process(frames[i]).data());
    i = i + 1 < frames.size() ? i + 1 : 0;
  }
}
BENCHMARK(BM_TrackTalking720x576)->Arg(0)->Arg(1)->Arg(2)->Arg(3)->Arg(4);

}  // namespace

BENCHMARK_MAIN();
