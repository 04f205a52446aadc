// Our fit from a box against OpenCV contrib's cv::face::FacemarkAAM, in one
// run on the same images and the same boxes.
//
//   AAM_DATA_DIR=../shared/data build/bench/bench_facemark
//
// IMM face database: both models are trained on persons 01-24 (144 images)
// and fitted to persons 25-30 (36 images) from the ground-truth bounding box
// jittered by +-10 % in x, y and size (std::mt19937(1), same boxes for all
// methods). Error = mean point-to-point distance / inter-ocular distance.
// Everything runs on one thread (cv::setNumThreads(1), BuildOptions::threads
// = 1, InitOptions::threads = 1) so the times compare like with like.
// Prints "skipped: data absent" and exits 0 when the database is missing.
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <regex>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/face/facemarkAAM.hpp>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "aam/fitter.h"
#include "aam/initialiser.h"
#include "aam/model_builder.h"
#include "aam/shape.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr int kLastTrainPerson = 24;  // persons 01-24 train, 25-30 test
constexpr double kBoxJitter = 0.10;   // fraction of the box size
// Eye contours of the IMM annotation (0-based point indices, inclusive).
constexpr int kEyeA[2] = {13, 20};
constexpr int kEyeB[2] = {21, 28};
constexpr double kGoodError = 0.06, kFairError = 0.10;
// 1 = all 144 training images; 2 = every second one, for when FacemarkAAM's
// training takes more than about ten minutes.
constexpr int kFacemarkTrainStride = 1;
constexpr double kSlowTrainingSeconds = 600;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

std::string MachineName() {
  cpu_set_t set;
  const int cores = sched_getaffinity(0, sizeof(set), &set) == 0 ? CPU_COUNT(&set) : 0;
  std::ifstream in("/proc/cpuinfo");
  std::string line, model = "unknown CPU";
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) {
      const size_t colon = line.find(':');
      if (colon != std::string::npos) model = line.substr(line.find_first_not_of(" \t", colon + 1));
      break;
    }
  }
  return model + ", nproc " + std::to_string(cores);
}

struct Split {
  std::vector<std::string> train, test;
};

// NN-K[mf].jpg, sorted by name; persons up to kLastTrainPerson train.
Split ListImages(const fs::path& dir) {
  static const std::regex kName(R"((\d\d)-\d[mf]\.jpg)");
  Split split;
  std::vector<fs::path> images;
  for (const auto& entry : fs::directory_iterator(dir))
    if (std::regex_match(entry.path().filename().string(), kName)) images.push_back(entry.path());
  std::sort(images.begin(), images.end());
  for (const auto& p : images) {
    const int person = std::stoi(p.filename().string().substr(0, 2));
    (person <= kLastTrainPerson ? split.train : split.test).push_back(p.string());
  }
  return split;
}

double InterOcular(const aam::Shape& truth) {
  auto centroid = [&](const int range[2]) -> Eigen::Vector2d {
    return truth.middleCols(range[0], range[1] - range[0] + 1).rowwise().mean();
  };
  return (centroid(kEyeA) - centroid(kEyeB)).norm();
}

double NormalisedError(const aam::Shape& shape, const aam::Shape& truth) {
  return (shape - truth).colwise().norm().mean() / InterOcular(truth);
}

// Uniform in [-1, 1) straight from the generator's bits, so the boxes do not
// depend on the standard library's distribution algorithms.
double UniformSigned(std::mt19937& rng) {
  return 2.0 * (static_cast<double>(rng()) / 4294967296.0) - 1.0;
}

aam::Box JitteredBox(const aam::Shape& truth, std::mt19937& rng) {
  const aam::Box b = aam::BoundingBox(truth);
  const double dx = kBoxJitter * UniformSigned(rng);
  const double dy = kBoxJitter * UniformSigned(rng);
  const double ds = kBoxJitter * UniformSigned(rng);
  const double cx = b.x + 0.5 * b.width + dx * b.width;
  const double cy = b.y + 0.5 * b.height + dy * b.height;
  aam::Box box;
  box.width = b.width * (1 + ds);
  box.height = b.height * (1 + ds);
  box.x = cx - 0.5 * box.width;
  box.y = cy - 0.5 * box.height;
  return box;
}

std::vector<cv::Point2f> ToPoints(const aam::Shape& s) {
  std::vector<cv::Point2f> p(s.cols());
  for (int i = 0; i < s.cols(); ++i) p[i] = {static_cast<float>(s(0, i)), static_cast<float>(s(1, i))};
  return p;
}

aam::Shape ToShape(const std::vector<cv::Point2f>& p) {
  aam::Shape s(2, static_cast<int>(p.size()));
  for (size_t i = 0; i < p.size(); ++i) s.col(static_cast<int>(i)) << p[i].x, p[i].y;
  return s;
}

// FacemarkAAM returns each face's landmarks as a CV_32FC2 row or column.
aam::Shape ToShape(const cv::Mat& m) {
  if (m.type() != CV_32FC2 || !m.isContinuous()) throw aam::Error("FacemarkAAM returned an unexpected landmark type");
  const auto* p = m.ptr<cv::Point2f>();
  return ToShape(std::vector<cv::Point2f>(p, p + m.total()));
}

// FacemarkAAM's fit starts from  scale * R * s0 + t  in image pixels (its
// fitImpl resizes the image by 1/scale and maps the result back, so the
// model_scale_idx does not change where the start lands). With R = I this
// puts the bounding box of s0 into `box` exactly as aam::StartFromBox puts
// our mean shape: same centre, scale = mean of the width and height ratios.
cv::face::FacemarkAAM::Config BoxConfig(const std::vector<cv::Point2f>& s0, const aam::Box& box, int scale_idx) {
  const aam::Box mb = aam::BoundingBox(ToShape(s0));
  const double s = 0.5 * (box.width / mb.width + box.height / mb.height);
  const cv::Point2f t(static_cast<float>(box.x + 0.5 * box.width - s * (mb.x + 0.5 * mb.width)),
                      static_cast<float>(box.y + 0.5 * box.height - s * (mb.y + 0.5 * mb.height)));
  return cv::face::FacemarkAAM::Config(cv::Mat::eye(2, 2, CV_32F), t, static_cast<float>(s), scale_idx);
}

cv::Mat Grey(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat grey;
  cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  return grey;
}

// How far a start shape's bounding box is from the box it was placed in.
struct Placement {
  double max_centre_px = 0;   // centre offset
  double max_size_ratio = 0;  // |width or height ratio - 1|
  void Add(const aam::Shape& start, const aam::Box& box) {
    const aam::Box b = aam::BoundingBox(start);
    const double dx = (b.x + 0.5 * b.width) - (box.x + 0.5 * box.width);
    const double dy = (b.y + 0.5 * b.height) - (box.y + 0.5 * box.height);
    max_centre_px = std::max(max_centre_px, std::hypot(dx, dy));
    max_size_ratio = std::max({max_size_ratio, std::abs(b.width / box.width - 1), std::abs(b.height / box.height - 1)});
  }
};

struct Row {
  std::string name;
  std::vector<double> errors;  // +inf for a fit that threw
  std::vector<double> ms;      // empty for the start rows
  int failures = 0;
  std::string note;
};

double Median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double Mean(const std::vector<double>& v) {
  double sum = 0;
  for (double x : v) sum += x;
  return v.empty() ? std::numeric_limits<double>::quiet_NaN() : sum / static_cast<double>(v.size());
}

double FractionBelow(const std::vector<double>& v, double limit) {
  return static_cast<double>(std::count_if(v.begin(), v.end(), [&](double e) { return e < limit; })) /
         static_cast<double>(v.size());
}

void PrintTable(const std::vector<Row>& rows) {
  std::printf("%-40s %8s %8s %7s %7s %10s  %s\n", "method", "mean", "median", "<0.06", "<0.10",
              "median ms", "notes");
  for (const Row& r : rows) {
    char ms[32] = "-";
    if (!r.ms.empty()) std::snprintf(ms, sizeof ms, "%.1f", Median(r.ms));
    std::printf("%-40s %8.4f %8.4f %7.3f %7.3f %10s  %s\n", r.name.c_str(), Mean(r.errors), Median(r.errors),
                FractionBelow(r.errors, kGoodError), FractionBelow(r.errors, kFairError), ms, r.note.c_str());
  }
}

int Run() {
  const char* env = std::getenv("AAM_DATA_DIR");
  const fs::path dir = fs::path(env ? env : "../shared/data") / "imm_face_db";
  if (!fs::is_directory(dir)) {
    std::printf("bench_facemark: skipped: data absent (%s; set AAM_DATA_DIR)\n", dir.string().c_str());
    return 0;
  }
  cv::setNumThreads(1);
  std::printf("bench_facemark: machine %s; OpenCV %s; one thread throughout\n", MachineName().c_str(),
              CV_VERSION);

  const Split split = ListImages(dir);
  const aam::TrainingSet train = aam::LoadTrainingSet(split.train);
  const aam::TrainingSet test = aam::LoadTrainingSet(split.test);
  std::printf("data: %s, train %zu images (persons 01-%02d), test %zu images\n", dir.string().c_str(),
              train.samples.size(), kLastTrainPerson, test.samples.size());

  // --- Ours.
  aam::BuildOptions bo;
  bo.levels = 3;
  bo.reference_scale = 0.5;
  bo.shape_variance = 0.95;  // README: the IMM faces keep the paper's fraction
  bo.combined_variance = 0.8;
  bo.texture_variance = 0.6;
  bo.threads = 1;
  auto t0 = Clock::now();
  const aam::Model model = aam::BuildModel(train, bo);
  const double our_build_s = Seconds(t0);
  const fs::path our_file = fs::temp_directory_path() / ("bench_facemark_ours_" + std::to_string(getpid()) + ".aam");
  t0 = Clock::now();
  model.Save(our_file.string());
  const double our_save_s = Seconds(t0);
  fs::remove(our_file);

  // --- FacemarkAAM.
  const fs::path fm_file = fs::temp_directory_path() / ("bench_facemark_" + std::to_string(getpid()) + ".yaml");
  cv::face::FacemarkAAM::Params fp;
  fp.model_filename = fm_file.string();
  fp.scales = {1.0f, 2.0f};
  fp.verbose = false;
  std::vector<cv::Mat> fm_images;  // FacemarkAAM keeps only headers until training()
  std::vector<std::vector<cv::Point2f>> fm_points;
  for (size_t i = 0; i < train.samples.size(); i += kFacemarkTrainStride) {
    fm_images.push_back(Grey(train.samples[i].image));
    fm_points.push_back(ToPoints(train.samples[i].points));
  }
  cv::Ptr<cv::face::FacemarkAAM> facemark = cv::face::FacemarkAAM::create(fp);
  t0 = Clock::now();
  for (size_t i = 0; i < fm_images.size(); ++i) facemark->addTrainingSample(fm_images[i], fm_points[i]);
  facemark->training();
  const double fm_train_s = Seconds(t0);
  fm_images.clear();
  cv::face::FacemarkAAM::Data fm_data;
  facemark->getData(&fm_data);
  // The same model with no iterations returns its start shape: the check
  // that BoxConfig puts s0 where we think.
  cv::face::FacemarkAAM::Params fp0 = fp;
  fp0.n_iter = 0;
  cv::Ptr<cv::face::FacemarkAAM> facemark_start = cv::face::FacemarkAAM::create(fp0);
  facemark_start->loadModel(fm_file.string());
  fs::remove(fm_file);

  std::printf("model building (one thread, images already loaded):\n");
  std::printf("  ours        %7.1f s  (BuildModel, 3 levels; Save %.2f s more)\n", our_build_s, our_save_s);
  std::printf("  FacemarkAAM %7.1f s  (addTrainingSample x %zu + training(), scales {1, 2}, incl. writing its "
              "YAML model)\n",
              fm_train_s, fm_points.size());
  if (kFacemarkTrainStride > 1)
    std::printf("  FacemarkAAM trained on every %d. image only (%zu of %zu) to bound its training time\n",
                kFacemarkTrainStride, fm_points.size(), train.samples.size());
  if (fm_train_s > kSlowTrainingSeconds)
    std::printf("  note: FacemarkAAM training exceeded %.0f s; set kFacemarkTrainStride = 2\n",
                kSlowTrainingSeconds);
  std::printf("  ratio FacemarkAAM/ours %.1fx\n\n", fm_train_s / our_build_s);

  // --- Fits.
  std::mt19937 rng(1);
  std::vector<aam::Box> boxes;
  for (const auto& s : test.samples) boxes.push_back(JitteredBox(s.points, rng));

  Row our_start{"start: our mean shape in box"}, fm_start{"start: FacemarkAAM s0 in box"};
  Row detect{"ours Initialiser::Detect(region=box)"}, fit{"ours Fitter::Fit(StartFromBox)"};
  // The box search without the +-sigma starts of the first mode: a third of
  // the configurations.
  Row light{"ours Detect(region=box, param_modes=0)"};
  // The box search followed by the project-out stage (README: settings from
  // cross-validation on persons 01-24).
  Row refined{"ours Detect(region=box) + project-out"};
  Row fm1{"FacemarkAAM fitConfig scale 1"}, fm2{"FacemarkAAM fitConfig scale 2"};
  Placement our_place, fm_place;

  aam::InitOptions io;
  io.threads = 1;
  const aam::Initialiser initialiser(model, io);
  aam::InitOptions io_light = io;
  io_light.param_modes = 0;
  aam::FitOptions refine_options;
  refine_options.refine_iterations = 20;
  refine_options.refine_shape_prior = 100;
  const aam::Initialiser refining(model, io, refine_options);
  const aam::Fitter fitter(model);
  aam::ImagePyramid pyramid;
  aam::FitWorkspace workspace;
  aam::FitResult result;

  for (size_t i = 0; i < test.samples.size(); ++i) {
    const aam::TrainingSample& sample = test.samples[i];
    const aam::Shape& truth = sample.points;
    const aam::Box& box = boxes[i];

    const aam::FitState start = aam::StartFromBox(model, box);
    const aam::Shape start_shape = start.image_from_model * model.ShapeInstance(0, start.params);
    our_start.errors.push_back(NormalisedError(start_shape, truth));
    our_place.Add(start_shape, box);

    // A box-narrowed Algorithm 1 into `row`, timed with its pyramid; when
    // nothing passes, the plain fit from the box is what it returns.
    auto search = [&](const aam::Initialiser& searcher, const aam::InitOptions& options, Row& row) {
      aam::SearchArea area;
      area.region = box;
      t0 = Clock::now();
      pyramid.Build(sample.image, model.num_levels(), model.channels());
      const std::vector<aam::FitResult> found = searcher.Detect(pyramid, options, area);
      if (found.empty()) {
        fitter.Fit(pyramid, start, workspace, &result);
        ++row.failures;
      }
      row.ms.push_back(1e3 * Seconds(t0));
      row.errors.push_back(NormalisedError(found.empty() ? result.shape_in_image : found[0].shape_in_image, truth));
    };
    search(initialiser, io, detect);
    search(refining, io, refined);
    search(initialiser, io_light, light);

    t0 = Clock::now();
    pyramid.Build(sample.image, model.num_levels(), model.channels());
    fitter.Fit(pyramid, aam::StartFromBox(model, box), workspace, &result);
    fit.ms.push_back(1e3 * Seconds(t0));
    fit.errors.push_back(NormalisedError(result.shape_in_image, truth));

    const std::vector<cv::Rect> rois{cv::Rect(static_cast<int>(box.x), static_cast<int>(box.y),
                                              static_cast<int>(box.width), static_cast<int>(box.height))};
    std::vector<cv::Mat> landmarks;
    facemark_start->fitConfig(sample.image, rois, landmarks, {BoxConfig(fm_data.s0, box, 0)});
    const aam::Shape fm_start_shape = ToShape(landmarks.at(0));
    fm_start.errors.push_back(NormalisedError(fm_start_shape, truth));
    fm_place.Add(fm_start_shape, box);

    for (auto [row, idx] : {std::pair{&fm1, 0}, std::pair{&fm2, 1}}) {
      landmarks.clear();
      t0 = Clock::now();
      try {
        facemark->fitConfig(sample.image, rois, landmarks, {BoxConfig(fm_data.s0, box, idx)});
        row->ms.push_back(1e3 * Seconds(t0));
        row->errors.push_back(NormalisedError(ToShape(landmarks.at(0)), truth));
      } catch (const cv::Exception& e) {
        row->ms.push_back(1e3 * Seconds(t0));
        row->errors.push_back(std::numeric_limits<double>::infinity());
        ++row->failures;
        std::fprintf(stderr, "FacemarkAAM scale %d threw on %s: %s\n", idx + 1, sample.name.c_str(), e.what());
      }
    }
  }
  for (Row* r : {&detect, &light, &refined})
    if (r->failures) r->note = std::to_string(r->failures) + " fell back to Fit(StartFromBox)";
  for (Row* r : {&fm1, &fm2})
    if (r->failures) r->note = std::to_string(r->failures) + " threw (error = inf)";
  our_start.note = "max centre offset " + std::to_string(our_place.max_centre_px).substr(0, 5) +
                   " px, max |size ratio-1| " + std::to_string(our_place.max_size_ratio).substr(0, 5);
  fm_start.note = "max centre offset " + std::to_string(fm_place.max_centre_px).substr(0, 5) +
                  " px, max |size ratio-1| " + std::to_string(fm_place.max_size_ratio).substr(0, 5);

  std::printf("fits from the ground-truth box jittered +-%.0f %% (x, y, size; std::mt19937(1)), %zu test images;\n"
              "error = mean point-to-point / inter-ocular distance; times include building the pyramid\n"
              "(ours) or the grey conversion and resize (FacemarkAAM); medians over the images\n\n",
              100 * kBoxJitter, test.samples.size());
  PrintTable({our_start, fm_start, detect, light, refined, fit, fm1, fm2});

  std::printf("\nratios FacemarkAAM / ours (this run):\n");
  std::printf("%-32s %-38s %12s %12s %12s\n", "FacemarkAAM", "ours", "median time", "mean error",
              "median error");
  for (const Row* f : {&fm1, &fm2})
    for (const Row* o : {&detect, &light, &refined, &fit})
      std::printf("%-32s %-38s %11.1fx %11.2fx %11.2fx\n", f->name.c_str(), o->name.c_str(),
                  Median(f->ms) / Median(o->ms), Mean(f->errors) / Mean(o->errors),
                  Median(f->errors) / Median(o->errors));
  return 0;
}

}  // namespace

int main() {
  try {
    return Run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_facemark: %s\n", e.what());
    return 1;
  }
}
