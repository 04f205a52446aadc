// aam-eval: reproducible accuracy and speed numbers on the IMM faces, the
// FGNet talking face and the synthetic cassette sequence.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <regex>
#include <set>
#include <string>
#include <system_error>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "aam/annotation_io.h"
#include "aam/error.h"
#include "aam/fitter.h"
#include "aam/initialiser.h"
#include "aam/model_builder.h"
#include "aam/tracker.h"
#include "synthetic.h"
#include "tool_common.h"

namespace {

namespace fs = std::filesystem;
using aam::tools::ParseDouble;
using aam::tools::ParseInt;
using aam::tools::UsageError;

constexpr char kTool[] = "aam-eval";
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

constexpr char kUsage[] =
    "usage: aam-eval imm --data DIR [options]\n"
    "       aam-eval talking --data DIR [options]\n"
    "       aam-eval synth [options]\n"
    "\n"
    "Builds a model and measures how well it fits; every number is reproducible\n"
    "from the options (all randomness is seeded).\n"
    "\n"
    "imm: IMM face database (DIR/NN-K{m,f}.jpg + .asf; NN = person). Builds from the\n"
    "training persons, then fits every test image from its ground-truth landmark box\n"
    "perturbed by up to +-P in position and size (uniform, seeded), with the default\n"
    "fit options (coarse to fine, 20 iterations per level). Error = mean point-to-point\n"
    "distance / inter-ocular distance (centroids of points 13-20 and 21-28).\n"
    "  --train LIST          training persons (default 1-24)\n"
    "  --test LIST           test persons (default 25-30)\n"
    "  --predictor P         jacobian | regression (default jacobian)\n"
    "  --perturb P           box perturbation, fraction of the box size (default 0.1)\n"
    "  --seed N              seed of the perturbations and the build (default 1)\n"
    "  --levels N, --reference-scale F, --shape-variance F (default: automatic),\n"
    "  --shape-mode-px P (default 0.3),\n"
    "  --texture-variance F,\n"
    "  --combined-variance F, --shape-modes N, --texture-modes N,\n"
    "  --combined-modes N    model-building options, as aam-build (any subcommand)\n"
    "  --box-search          fit from the box by Algorithm 1 narrowed to the box (the\n"
    "                        search ranges of a prior) instead of one fit from it\n"
    "  --from-truth          diagnostic: one fit started at the ground truth projected\n"
    "                        on the model (where the error minimum lies, not the search)\n"
    "  --refine N            final project-out refinement of pose and shape at level 0,\n"
    "                        at most N Gauss-Newton iterations (default 0 = off)\n"
    "  --refine-modes K      texture modes projected out (default -1 = all of level 0)\n"
    "  --refine-prior W      weight of the shape prior in the refinement (default 0)\n"
    "  --refine-polish N     after the inverse-compositional iterations, at most N\n"
    "                        steps along the image's own gradient of E (default 4)\n"
    "  --refine-method M     ic (inverse compositional, default) | fd (finite\n"
    "                        differences on the image, the slower reference)\n"
    "  --norm N              the fit's error norm: l2 (default) | huber | robust (the\n"
    "                        occlusion-robust fit, ErrorNorm::kRobust)\n"
    "  --auto                also run Algorithm 1 over the whole image, without a box\n"
    "  --auto-stride K       ... on every Kth test image only (default 1; the whole-image\n"
    "                        search can take minutes per image when the model's\n"
    "                        convergence range is small, see aam-info)\n"
    "  --ced OUT.png         cumulative error distribution plot\n"
    "  --csv OUT.csv         one row per test image\n"
    "  --model-out M         save the model built\n"
    "  --model M             use this model instead of building one (it must have\n"
    "                        been built from the same training set to be fair)\n"
    "  --verbose             one line per test image\n"
    "\n"
    "talking: FGNet talking face (DIR/images/franck_NNNNN.jpg, DIR/points/*.pts).\n"
    "Builds a person-specific model from the training frames, then runs the tracker\n"
    "(default options, automatic initialisation) over the test frames in order.\n"
    "Error = mean point-to-point distance in pixels.\n"
    "  --train LIST          training frames (default 0,10,...,90)\n"
    "  --frames LIST         tracked frames, in order (default 100-199)\n"
    "  --track-iterations N  the tracker's iterations per level (default 3)\n"
    "  --step-halvings N     the tracker's retries of a rejected step, each at half\n"
    "                        the last (default the tracker's)\n"
    "  --refine N, --refine-prior W, --refine-method M, --refine-polish N\n"
    "                        the tracker's project-out stage, as for imm (default:\n"
    "                        the tracker's, 3 iterations, inverse compositional, no\n"
    "                        polish; --refine 0 turns it off)\n"
    "  --norm N              the tracker's error norm, as for imm\n"
    "  --predictor P         jacobian | regression (default jacobian)\n"
    "  --ced OUT.png, --csv OUT.csv, --model-out M, --model M, --verbose: as for imm\n"
    "\n"
    "synth: the synthetic DAT cassette (the paper's section 4 experiment). Builds from\n"
    "the training views and reports (a) Algorithm 1 on every 10th frame, (b) tracking\n"
    "the whole sequence, (c) convergence from +-10 % pose perturbations of the truth.\n"
    "Errors are mean point-to-point distances in QCIF pixels.\n"
    "  --frames N            length of the sequence (default 300)\n"
    "  --seed N              seed of the sequence and the trials (default 1)\n"
    "\n"
    "Common options:\n"
    "  --threads N           threads for building and for Algorithm 1 in imm/synth,\n"
    "                        0 = all cores (default 0); the tracker keeps its defaults\n"
    "  --help                show this text\n"
    "\n"
    "LIST: comma-separated numbers and ranges, e.g. 1-24 or 0,10,...,90.\n";

aam::ErrorNorm ParseNorm(const std::string& v) {
  if (v == "l2") return aam::ErrorNorm::kL2;
  if (v == "huber") return aam::ErrorNorm::kHuber;
  if (v == "robust") return aam::ErrorNorm::kRobust;
  throw UsageError("--norm: expected l2, huber or robust, got '" + v + "'");
}

aam::FitOptions::RefineMethod ParseRefineMethod(const std::string& v) {
  if (v == "ic") return aam::FitOptions::RefineMethod::kInverseCompositional;
  if (v == "fd") return aam::FitOptions::RefineMethod::kFiniteDifference;
  throw UsageError("--refine-method: expected ic or fd, got '" + v + "'");
}

// ---------------------------------------------------------------------------
// Statistics and the cumulative error distribution plot.

double Mean(const std::vector<double>& v) {
  if (v.empty()) return NAN;
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double Max(const std::vector<double>& v) { return v.empty() ? NAN : *std::max_element(v.begin(), v.end()); }

double FractionBelow(const std::vector<double>& v, double limit) {
  if (v.empty()) return NAN;
  return static_cast<double>(std::count_if(v.begin(), v.end(), [&](double x) { return x < limit; })) /
         static_cast<double>(v.size());
}

double MeanPointError(const aam::Shape& a, const aam::Shape& b) {
  return (a - b).colwise().norm().mean();
}

struct Curve {
  std::string name;
  std::vector<double> errors;  // +inf for a failure (never reaches the curve)
};

// A cumulative error distribution: fraction of cases with error <= x.
void WriteCedPlot(const std::string& path, const std::vector<Curve>& curves, double x_max, double x_step,
                  const std::string& x_label, const std::string& title) {
  constexpr int kWidth = 760, kHeight = 520;
  constexpr int kLeft = 80, kRight = 24, kTop = 44, kBottom = 64;
  const int pw = kWidth - kLeft - kRight, ph = kHeight - kTop - kBottom;
  cv::Mat img(kHeight, kWidth, CV_8UC3, cv::Scalar(255, 255, 255));
  auto px = [&](double x, double y) {
    return cv::Point(kLeft + static_cast<int>(std::lround(pw * std::clamp(x / x_max, 0.0, 1.0))),
                     kTop + ph - static_cast<int>(std::lround(ph * std::clamp(y, 0.0, 1.0))));
  };
  const cv::Scalar grid(225, 225, 225), axis(0, 0, 0), text(30, 30, 30);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const int nx = static_cast<int>(std::lround(x_max / x_step));
  for (int i = 0; i <= nx; ++i) {
    const double x = i * x_step;
    cv::line(img, px(x, 0), px(x, 1), grid, 1);
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", x);
    int base = 0;
    const cv::Size ts = cv::getTextSize(buf, font, 0.42, 1, &base);
    cv::putText(img, buf, px(x, 0) + cv::Point(-ts.width / 2, 18), font, 0.42, text, 1, cv::LINE_AA);
  }
  for (int i = 0; i <= 10; ++i) {
    const double y = i / 10.0;
    cv::line(img, px(0, y), px(x_max, y), grid, 1);
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.1f", y);
    cv::putText(img, buf, px(0, y) + cv::Point(-34, 5), font, 0.42, text, 1, cv::LINE_AA);
  }
  cv::rectangle(img, px(0, 1), px(x_max, 0), axis, 1);
  {
    int base = 0;
    const cv::Size ts = cv::getTextSize(x_label, font, 0.5, 1, &base);
    cv::putText(img, x_label, cv::Point(kLeft + (pw - ts.width) / 2, kHeight - 18), font, 0.5, axis, 1,
                cv::LINE_AA);
    const cv::Size tt = cv::getTextSize(title, font, 0.6, 1, &base);
    cv::putText(img, title, cv::Point((kWidth - tt.width) / 2, 28), font, 0.6, axis, 1, cv::LINE_AA);
    // The y label, drawn horizontally and turned a quarter.
    const std::string y_label = "fraction of cases with error <= x";
    const cv::Size ys = cv::getTextSize(y_label, font, 0.5, 1, &base);
    cv::Mat label(ys.height + 8, ys.width + 4, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::putText(label, y_label, cv::Point(2, ys.height + 2), font, 0.5, axis, 1, cv::LINE_AA);
    cv::Mat turned;
    cv::rotate(label, turned, cv::ROTATE_90_COUNTERCLOCKWISE);
    const int y0 = kTop + (ph - turned.rows) / 2;
    if (y0 >= 0 && y0 + turned.rows <= kHeight) turned.copyTo(img(cv::Rect(8, y0, turned.cols, turned.rows)));
  }
  static const cv::Scalar kColours[] = {{200, 90, 20}, {30, 30, 210}, {40, 160, 40}, {150, 40, 150},
                                        {0, 140, 230}, {90, 90, 90}};
  // Curves first, then the legend in the top-left corner (CED curves rise to
  // the right, so that corner is the emptiest).
  std::vector<std::string> labels;
  int label_width = 0;
  for (const Curve& curve : curves) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "%s (n=%zu)", curve.name.c_str(), curve.errors.size());
    labels.push_back(buf);
    int base = 0;
    label_width = std::max(label_width, cv::getTextSize(buf, font, 0.45, 1, &base).width);
  }
  for (size_t c = 0; c < curves.size(); ++c) {
    const cv::Scalar colour = kColours[c % std::size(kColours)];
    std::vector<double> e = curves[c].errors;
    std::sort(e.begin(), e.end());
    const double n = static_cast<double>(e.size());
    std::vector<cv::Point> pts = {px(0, 0)};
    size_t k = 0;
    for (; k < e.size() && e[k] <= x_max; ++k) {
      pts.push_back(px(e[k], k / n));
      pts.push_back(px(e[k], (k + 1) / n));
    }
    pts.push_back(px(x_max, k / n));
    cv::polylines(img, pts, false, colour, 2, cv::LINE_AA);
  }
  const cv::Rect legend(kLeft + 10, kTop + 10, label_width + 56, 22 * static_cast<int>(curves.size()) + 8);
  cv::rectangle(img, legend, cv::Scalar(255, 255, 255), cv::FILLED);
  cv::rectangle(img, legend, cv::Scalar(160, 160, 160), 1);
  for (size_t c = 0; c < curves.size(); ++c) {
    const cv::Scalar colour = kColours[c % std::size(kColours)];
    const cv::Point at(legend.x + 8, legend.y + 20 + 22 * static_cast<int>(c));
    cv::line(img, at + cv::Point(0, -5), at + cv::Point(28, -5), colour, 2, cv::LINE_AA);
    cv::putText(img, labels[c], at + cv::Point(36, 0), font, 0.45, text, 1, cv::LINE_AA);
  }
  aam::tools::WriteImage(path, img);
}

// ---------------------------------------------------------------------------
// Options shared by the subcommands.

struct Common {
  std::string data_dir;
  std::string ced_path, csv_path, model_out, model_in;
  bool verbose = false;
  aam::Predictor predictor = aam::Predictor::kJacobian;
  int threads = 0;
  uint32_t seed = 1;
  aam::BuildOptions build;  // --levels etc.; predictor/threads/seed set from above
};

aam::Predictor ParsePredictor(const std::string& option, const std::string& v) {
  if (v == "jacobian") return aam::Predictor::kJacobian;
  if (v == "regression") return aam::Predictor::kRegression;
  throw UsageError(option + ": expected jacobian or regression, got '" + v + "'");
}

// Handles an option every subcommand takes; false when `args` is not one.
bool ParseCommon(aam::tools::ArgList& args, Common& c) {
  const std::string a = args.arg();
  if (args.Is("--data")) c.data_dir = args.Value();
  else if (args.Is("--ced")) c.ced_path = args.Value();
  else if (args.Is("--csv")) c.csv_path = args.Value();
  else if (args.Is("--model-out")) c.model_out = args.Value();
  else if (args.Is("--model")) c.model_in = args.Value();
  else if (args.Is("--verbose") || args.Is("-v")) c.verbose = true;
  else if (args.Is("--predictor")) c.predictor = ParsePredictor(a, args.Value());
  else if (args.Is("--threads")) c.threads = ParseInt(a, args.Value(), 0, 256);
  else if (args.Is("--seed")) c.seed = static_cast<uint32_t>(ParseInt(a, args.Value(), 0, 1000000000));
  else if (args.Is("--levels")) c.build.levels = ParseInt(a, args.Value(), 1, 6);
  else if (args.Is("--reference-scale")) c.build.reference_scale = ParseDouble(a, args.Value(), 0.05, 8);
  else if (args.Is("--shape-variance")) c.build.shape_variance = ParseDouble(a, args.Value(), 0.01, 1);
  else if (args.Is("--shape-mode-px")) c.build.shape_mode_px = ParseDouble(a, args.Value(), 1e-3, 100);
  else if (args.Is("--texture-variance")) c.build.texture_variance = ParseDouble(a, args.Value(), 0.01, 1);
  else if (args.Is("--combined-variance")) c.build.combined_variance = ParseDouble(a, args.Value(), 0.01, 1);
  else if (args.Is("--shape-modes")) c.build.max_shape_modes = ParseInt(a, args.Value(), 0, 10000);
  else if (args.Is("--texture-modes")) c.build.max_texture_modes = ParseInt(a, args.Value(), 0, 10000);
  else if (args.Is("--combined-modes")) c.build.max_combined_modes = ParseInt(a, args.Value(), 0, 10000);
  else return false;
  return true;
}

void CheckOutputs(const Common& c) {
  if (!c.ced_path.empty()) aam::tools::CheckOutputDirectory("--ced", c.ced_path);
  if (!c.csv_path.empty()) aam::tools::CheckOutputDirectory("--csv", c.csv_path);
  if (!c.model_out.empty()) aam::tools::CheckOutputDirectory("--model-out", c.model_out);
}

std::ofstream OpenCsv(const std::string& path) {
  std::ofstream out(path);
  if (!out) throw aam::Error(path + ": cannot open for writing");
  return out;
}

// Builds with a progress bar and prints the build time and the model's size
// (or loads the model given by --model instead).
aam::Model BuildTimed(const aam::TrainingSet& training, const aam::BuildOptions& options, const Common& c) {
  if (!c.model_in.empty()) {
    aam::Model model = aam::Model::Load(aam::ResolveModelPath(c.model_in));
    std::printf("model: loaded %s (not built: the training options are ignored)\n",
                c.model_in.c_str());
    std::fflush(stdout);
    return model;
  }
  aam::tools::Stopwatch clock;
  aam::tools::ProgressBar bar("building");
  aam::Model model =
      aam::BuildModel(training, options, [&](const std::string& stage, double f) { bar.Update(stage, f); });
  bar.Done();
  const double seconds = clock.Seconds();
  const aam::ModelSummary s = model.Summary();
  std::printf("build: %.1f s (%zu images, %s, %d levels, %zu shape / %zu texture / %d combined modes at "
              "level 0, %d threads)\n",
              seconds, training.samples.size(), aam::PredictorName(options.predictor), model.num_levels(),
              s.shape_variance.size(), s.levels[0].texture_variance.size(), model.num_params(0),
              aam::EffectiveThreads(options.threads));
  if (!c.model_out.empty()) {
    model.Save(c.model_out);
    std::printf("wrote model %s\n", c.model_out.c_str());
  }
  std::fflush(stdout);
  return model;
}

std::string Percent(double f) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%5.1f %%", 100 * f);
  return buf;
}

// ---------------------------------------------------------------------------
// imm

struct ImmImage {
  std::string path;
  int person = 0;
};

std::vector<ImmImage> ListImm(const std::string& dir) {
  static const std::regex kName(R"((\d+)-(\d+)[mf]\.jpg)", std::regex::icase);
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw aam::Error(dir + ": not a directory (--data)");
  std::vector<ImmImage> out;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::smatch m;
    const std::string name = it->path().filename().string();
    if (std::regex_match(name, m, kName)) out.push_back({it->path().string(), std::stoi(m[1].str())});
  }
  if (ec) throw aam::Error(dir + ": cannot list directory: " + ec.message());
  if (out.empty()) throw aam::Error(dir + ": holds no IMM images (NN-K{m,f}.jpg)");
  std::sort(out.begin(), out.end(), [](const ImmImage& a, const ImmImage& b) { return a.path < b.path; });
  return out;
}

// Inter-ocular distance of the IMM 58-point markup: eye centroids.
double InterOcular(const aam::Shape& s) {
  if (s.cols() != 58) throw aam::Error("inter-ocular distance: expected the 58-point IMM markup");
  const Eigen::Vector2d right = s.middleCols(13, 8).rowwise().mean();
  const Eigen::Vector2d left = s.middleCols(21, 8).rowwise().mean();
  return (right - left).norm();
}

void PrintRow(const char* name, const std::vector<double>& e, const std::string& extra) {
  std::printf("  %-26s %7.4f %7.4f %7s %7s   %s\n", name, Mean(e), Median(e), Percent(FractionBelow(e, 0.06)).c_str(),
              Percent(FractionBelow(e, 0.10)).c_str(), extra.c_str());
}

int RunImm(int argc, char** argv) {
  Common c;
  std::string train_text = "1-24", test_text = "25-30";
  double perturb = 0.1;
  bool run_auto = false, box_search = false, from_truth = false;
  int auto_stride = 1;
  aam::FitOptions fit_options;
  for (aam::tools::ArgList args(argc, argv, 2); args.Next();) {
    if (ParseCommon(args, c)) continue;
    if (args.Is("--train")) train_text = args.Value();
    else if (args.Is("--test")) test_text = args.Value();
    else if (args.Is("--perturb")) perturb = ParseDouble(args.arg(), args.Value(), 0, 0.5);
    else if (args.Is("--auto")) run_auto = true;
    else if (args.Is("--box-search")) box_search = true;
    else if (args.Is("--from-truth")) from_truth = true;
    else if (args.Is("--refine")) fit_options.refine_iterations = ParseInt(args.arg(), args.Value(), 0, 1000);
    else if (args.Is("--refine-modes")) fit_options.refine_texture_modes = ParseInt(args.arg(), args.Value(), -1, 100000);
    else if (args.Is("--refine-prior")) fit_options.refine_shape_prior = ParseDouble(args.arg(), args.Value(), 0, 1e6);
    else if (args.Is("--refine-polish"))
      fit_options.refine_polish_iterations = ParseInt(args.arg(), args.Value(), 0, 1000);
    else if (args.Is("--refine-method")) fit_options.refine_method = ParseRefineMethod(args.Value());
    else if (args.Is("--norm")) fit_options.norm = ParseNorm(args.Value());
    else if (args.Is("--auto-stride")) auto_stride = ParseInt(args.arg(), args.Value(), 1, 100000);
    else throw UsageError("imm: unknown option or argument '" + args.arg() + "'");
  }
  if (c.data_dir.empty()) throw UsageError("imm: --data DIR is required");
  const std::vector<int> train_list = aam::tools::ParseIndexList("--train", train_text);
  const std::vector<int> test_list = aam::tools::ParseIndexList("--test", test_text);
  const std::set<int> train_persons(train_list.begin(), train_list.end());
  const std::set<int> test_persons(test_list.begin(), test_list.end());
  CheckOutputs(c);

  std::vector<std::string> train_files, test_files;
  for (const ImmImage& im : ListImm(c.data_dir)) {
    if (train_persons.count(im.person)) train_files.push_back(im.path);
    if (test_persons.count(im.person)) test_files.push_back(im.path);
  }
  if (train_files.size() < 2) throw aam::Error("imm: fewer than two training images for --train " + train_text);
  if (test_files.empty()) throw aam::Error("imm: no test images for --test " + test_text);
  bool overlap = false;
  for (int p : test_persons) overlap = overlap || train_persons.count(p);
  std::printf("aam-eval imm: %s\n  train persons %s (%zu images), test persons %s (%zu images)%s\n",
              c.data_dir.c_str(), train_text.c_str(), train_files.size(), test_text.c_str(), test_files.size(),
              overlap ? "  [warning: train and test persons overlap]" : "");
  std::fflush(stdout);

  const aam::TrainingSet training = aam::LoadTrainingSet(train_files);
  aam::BuildOptions bo = c.build;
  bo.predictor = c.predictor;
  bo.threads = c.threads;
  bo.seed = c.seed;
  const aam::Model model = BuildTimed(training, bo, c);
  const aam::TrainingSet tests = aam::LoadTrainingSet(test_files);

  const aam::Fitter fitter(model, fit_options);
  aam::FitWorkspace workspace;
  aam::ImagePyramid pyramid;
  aam::InitOptions init_options;
  init_options.threads = c.threads;
  const aam::Initialiser initialiser(model, init_options, fit_options);
  std::mt19937 rng(c.seed);
  std::uniform_real_distribution<double> u(-perturb, perturb);
  if (run_auto)
    std::printf("auto: Algorithm 1 with %d search configurations per %dx%d image\n",
                initialiser.NumConfigurations(tests.samples[0].image.cols, tests.samples[0].image.rows, init_options),
                tests.samples[0].image.cols, tests.samples[0].image.rows);
  std::fflush(stdout);

  struct Row {
    std::string name;
    double start_error = 0, fit_error = 0, ms = 0;
    aam::FitResult fit;
    bool auto_tried = false, auto_found = false;
    double auto_error = kInf, auto_ms = 0;
  };
  std::vector<Row> rows;
  aam::tools::ProgressBar bar("fitting");
  for (size_t i = 0; i < tests.samples.size(); ++i) {
    const aam::TrainingSample& s = tests.samples[i];
    bar.Update(fs::path(s.name).filename().string(), static_cast<double>(i) / tests.samples.size());
    Row row;
    row.name = fs::path(s.name).filename().string();
    const double iod = InterOcular(s.points);
    const aam::Box gt = aam::BoundingBox(s.points);
    // Draw in a fixed order so every run sees the same boxes.
    const double dx = u(rng), dy = u(rng), ds = u(rng);
    const double w = gt.width * (1 + ds), h = gt.height * (1 + ds);
    const aam::Box box{gt.x + 0.5 * gt.width + dx * gt.width - 0.5 * w,
                       gt.y + 0.5 * gt.height + dy * gt.height - 0.5 * h, w, h};
    const aam::FitState start =
        from_truth ? aam::StartFromShape(model, s.points) : aam::StartFromBox(model, box);
    row.start_error = MeanPointError(start.image_from_model * model.ShapeInstance(0, start.params), s.points) / iod;
    pyramid.Build(s.image, model.num_levels(), model.channels());
    aam::tools::Stopwatch clock;
    bool searched = false;
    if (box_search && !from_truth) {
      // Algorithm 1 narrowed by the box (the issue's "prior knowledge").
      aam::SearchArea area;
      area.region = box;
      const std::vector<aam::FitResult> found = initialiser.Detect(pyramid, area);
      if (!found.empty()) {
        row.fit = found[0];
        searched = true;
      }
    }
    if (!searched) fitter.Fit(pyramid, start, workspace, &row.fit);
    row.ms = 1000 * clock.Seconds();
    row.fit_error = MeanPointError(row.fit.shape_in_image, s.points) / iod;
    if (run_auto && i % static_cast<size_t>(auto_stride) == 0) {
      row.auto_tried = true;
      aam::tools::Stopwatch auto_clock;
      const std::vector<aam::FitResult> found = initialiser.Detect(pyramid);
      row.auto_ms = 1000 * auto_clock.Seconds();
      row.auto_found = !found.empty();
      if (row.auto_found) row.auto_error = MeanPointError(found[0].shape_in_image, s.points) / iod;
    }
    if (c.verbose) {
      std::printf("  %-12s start %.4f fit %.4f (E %.4g, %s, %d it, %.1f ms)", row.name.c_str(), row.start_error,
                  row.fit_error, row.fit.error, row.fit.passed_quality ? "passed" : "failed",
                  row.fit.total_iterations(), row.ms);
      if (row.auto_tried)
        std::printf("  auto %s %.4f (%.0f ms)", row.auto_found ? "found" : "none",
                    row.auto_found ? row.auto_error : 0.0, row.auto_ms);
      std::printf("\n");
      std::fflush(stdout);
    }
    rows.push_back(std::move(row));
  }
  bar.Done();

  std::vector<double> start_e, fit_e, fit_ms, auto_e, auto_ms;
  int passed = 0, found = 0;
  for (const Row& r : rows) {
    start_e.push_back(r.start_error);
    fit_e.push_back(r.fit_error);
    fit_ms.push_back(r.ms);
    passed += r.fit.passed_quality;
    if (r.auto_tried) {
      auto_e.push_back(r.auto_error);
      auto_ms.push_back(r.auto_ms);
      found += r.auto_found;
    }
  }
  std::printf("error = mean point-to-point distance / inter-ocular distance, %zu test images\n", rows.size());
  std::printf("  %-26s %7s %7s %7s %7s\n", "", "mean", "median", "<0.06", "<0.10");
  char extra[160];
  PrintRow("start (mean shape in box)", start_e, "");
  std::snprintf(extra, sizeof extra, "passed quality %d/%zu, median %.1f ms/fit", passed, rows.size(),
                Median(fit_ms));
  PrintRow(from_truth ? "fit from ground truth" : "fit from box", fit_e, extra);
  std::printf("  (box: ground-truth landmark box, +-%g of its size in position and size, seed %u)\n", perturb,
              c.seed);
  if (run_auto) {
    std::vector<double> found_e;
    for (double e : auto_e)
      if (std::isfinite(e)) found_e.push_back(e);
    std::printf("  %-26s %7.4f %7.4f %7s %7s   found %d/%zu (%s with error < 0.10), median %.0f ms/search "
                "(%d threads)\n",
                "auto (Algorithm 1)", Mean(found_e), Median(found_e), Percent(FractionBelow(auto_e, 0.06)).c_str(),
                Percent(FractionBelow(auto_e, 0.10)).c_str(), found, auto_e.size(),
                Percent(FractionBelow(auto_e, 0.10)).c_str(), Median(auto_ms),
                aam::EffectiveThreads(c.threads));
    std::printf("  (auto: mean and median over the faces found; the fractions over all %zu searched%s)\n",
                auto_e.size(), auto_stride > 1 ? (", one test image in " + std::to_string(auto_stride)).c_str()
                                               : "");
  }

  if (!c.csv_path.empty()) {
    std::ofstream csv = OpenCsv(c.csv_path);
    csv << "image,start_error,fit_error,E,threshold,passed,iterations,termination,fit_ms";
    if (run_auto) csv << ",auto_found,auto_error,auto_ms";
    csv << "\n";
    for (const Row& r : rows) {
      csv << r.name << ',' << r.start_error << ',' << r.fit_error << ',' << r.fit.error << ','
          << r.fit.error_threshold << ',' << r.fit.passed_quality << ',' << r.fit.total_iterations() << ','
          << aam::TerminationName(r.fit.termination) << ',' << r.ms;
      if (r.auto_tried) csv << ',' << r.auto_found << ',' << (r.auto_found ? r.auto_error : -1) << ',' << r.auto_ms;
      else if (run_auto) csv << ",,,";  // not searched (--auto-stride)
      csv << "\n";
    }
    if (!csv) throw aam::Error(c.csv_path + ": write failed");
    std::printf("wrote %s\n", c.csv_path.c_str());
  }
  if (!c.ced_path.empty()) {
    std::vector<Curve> curves = {{"start: mean shape in perturbed box", start_e},
                                 {"fit from perturbed box", fit_e}};
    if (run_auto) curves.push_back({"automatic (Algorithm 1)", auto_e});
    WriteCedPlot(c.ced_path, curves, 0.20, 0.02, "mean point error / inter-ocular distance",
                 "IMM faces, persons " + test_text + " (trained on " + train_text + ")");
    std::printf("wrote %s\n", c.ced_path.c_str());
  }
  return 0;
}

// ---------------------------------------------------------------------------
// talking

std::string FrameName(int i) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "franck_%05d", i);
  return buf;
}

aam::TrainingSample LoadTalkingFrame(const std::string& dir, int i) {
  aam::TrainingSample s;
  s.name = (fs::path(dir) / "images" / (FrameName(i) + ".jpg")).string();
  s.image = aam::tools::ReadImage(s.name);
  s.points = aam::ReadPts((fs::path(dir) / "points" / (FrameName(i) + ".pts")).string(), s.image.cols,
                          s.image.rows)
                 .points;
  return s;
}

int RunTalking(int argc, char** argv) {
  Common c;
  std::string train_text = "0,10,...,90", frames_text = "100-199";
  aam::TrackerOptions tracker_options;
  for (aam::tools::ArgList args(argc, argv, 2); args.Next();) {
    if (ParseCommon(args, c)) continue;
    if (args.Is("--train")) train_text = args.Value();
    else if (args.Is("--refine")) tracker_options.fit.refine_iterations = ParseInt(args.arg(), args.Value(), 0, 1000);
    else if (args.Is("--refine-prior"))
      tracker_options.fit.refine_shape_prior = ParseDouble(args.arg(), args.Value(), 0, 1e6);
    else if (args.Is("--refine-polish"))
      tracker_options.fit.refine_polish_iterations = ParseInt(args.arg(), args.Value(), 0, 1000);
    else if (args.Is("--step-halvings"))
      tracker_options.fit.step_halvings = ParseInt(args.arg(), args.Value(), 0, 30);
    else if (args.Is("--refine-method")) tracker_options.fit.refine_method = ParseRefineMethod(args.Value());
    else if (args.Is("--norm")) tracker_options.fit.norm = ParseNorm(args.Value());
    else if (args.Is("--track-iterations"))
      tracker_options.fit.max_iterations = ParseInt(args.arg(), args.Value(), 1, 1000);
    else if (args.Is("--frames")) frames_text = args.Value();
    else throw UsageError("talking: unknown option or argument '" + args.arg() + "'");
  }
  if (c.data_dir.empty()) throw UsageError("talking: --data DIR is required");
  const std::vector<int> train = aam::tools::ParseIndexList("--train", train_text);
  const std::vector<int> frames = aam::tools::ParseIndexList("--frames", frames_text);
  if (train.size() < 2) throw UsageError("--train: needs at least two frames, got '" + train_text + "'");
  if (frames.empty()) throw UsageError("--frames: no frames in '" + frames_text + "'");
  CheckOutputs(c);
  const std::set<int> train_set(train.begin(), train.end());
  int overlap = 0;
  for (int f : frames) overlap += static_cast<int>(train_set.count(f));
  std::printf("aam-eval talking: %s\n  train frames %s (%zu), tracked frames %s (%zu)%s\n", c.data_dir.c_str(),
              train_text.c_str(), train.size(), frames_text.c_str(), frames.size(),
              overlap ? "  [warning: some tracked frames are training frames]" : "");
  std::fflush(stdout);

  aam::TrainingSet training;
  for (int i : train) training.samples.push_back(LoadTalkingFrame(c.data_dir, i));
  aam::BuildOptions bo = c.build;
  bo.predictor = c.predictor;
  bo.threads = c.threads;
  bo.seed = c.seed;
  const aam::Model model = BuildTimed(training, bo, c);

  aam::Tracker tracker(model, tracker_options);
  struct Row {
    int frame = 0;
    bool tracked = false;
    aam::TrackState state = aam::TrackState::kLost;
    double error = kInf, max_point = kInf, ms = 0, fit_error = 0, threshold = 0;
    double floor = 0;  // the ground truth projected on the model (the best any fit can do)
  };
  std::vector<Row> rows;
  aam::tools::ProgressBar bar("tracking");
  for (size_t k = 0; k < frames.size(); ++k) {
    bar.Update(FrameName(frames[k]), static_cast<double>(k) / frames.size());
    const aam::TrainingSample truth = LoadTalkingFrame(c.data_dir, frames[k]);
    Row row;
    row.frame = frames[k];
    const aam::FitState projected = aam::StartFromShape(model, truth.points);
    row.floor =
        MeanPointError(projected.image_from_model * model.ShapeInstance(0, projected.params), truth.points);
    aam::tools::Stopwatch clock;
    const std::vector<aam::TrackedObject>& objects = tracker.Process(truth.image);
    row.ms = 1000 * clock.Seconds();
    const aam::TrackedObject* best = nullptr;
    for (const aam::TrackedObject& o : objects) {
      if (o.state != aam::TrackState::kLost) {
        best = &o;
        break;
      }
      if (!best) best = &o;  // a track lost in this frame: keep its E for the log
    }
    if (best) {
      row.tracked = best->state != aam::TrackState::kLost;
      row.state = best->state;
      row.fit_error = best->fit.error;
      row.threshold = best->fit.error_threshold;
      if (row.tracked) {
        row.error = MeanPointError(best->fit.shape_in_image, truth.points);
        row.max_point = (best->fit.shape_in_image - truth.points).colwise().norm().maxCoeff();
      }
    }
    if (c.verbose) {
      if (row.tracked)
        std::printf("  %s %-11s error %6.2f px (worst point %5.1f), E %.4g, %.1f ms\n", FrameName(row.frame).c_str(),
                    aam::TrackStateName(row.state), row.error, row.max_point, row.fit_error, row.ms);
      else if (best)
        std::printf("  %s lost        (E %.4g > threshold %.4g), %.1f ms\n", FrameName(row.frame).c_str(),
                    row.fit_error, row.threshold, row.ms);
      else
        std::printf("  %s no object, %.1f ms\n", FrameName(row.frame).c_str(), row.ms);
      std::fflush(stdout);
    }
    rows.push_back(row);
  }
  bar.Done();

  std::vector<double> errors, all_errors, ms, floors;
  int losses = 0, reinit = 0, over6 = 0;
  double worst_point = 0;
  for (size_t k = 0; k < rows.size(); ++k) {
    const Row& r = rows[k];
    ms.push_back(r.ms);
    floors.push_back(r.floor);
    all_errors.push_back(r.error);
    if (!r.tracked) {
      ++losses;
      continue;
    }
    errors.push_back(r.error);
    worst_point = std::max(worst_point, r.max_point);
    over6 += r.error > 6.0;
    reinit += k > 0 && r.state == aam::TrackState::kInitialised;
  }
  std::printf("tracker (%d iterations per level, project-out stage %d, automatic initialisation):\n",
              tracker_options.fit.max_iterations, tracker_options.fit.refine_iterations);
  std::printf("  frames %zu, tracked %zu, losses (no tracked object) %d, re-initialisations %d\n", rows.size(),
              errors.size(), losses, reinit);
  std::printf("  point error (px, mean over 68 points per frame): mean %.2f, median %.2f, max %.2f; "
              "worst single point %.1f\n",
              Mean(errors), Median(errors), Max(errors), worst_point);
  std::printf("  frames with error > 6 px: %d\n", over6);
  std::printf("  model floor (ground truth projected on the model, pose fitted): mean %.2f px, max %.2f\n",
              Mean(floors), Max(floors));
  std::printf("  time: %.1f ms/frame mean, %.1f median, %.1f max (first frame %.1f ms incl. initialisation)\n",
              Mean(ms), Median(ms), Max(ms), ms.empty() ? 0.0 : ms[0]);
  if (!c.csv_path.empty()) {
    std::ofstream csv = OpenCsv(c.csv_path);
    csv << "frame,tracked,state,error_px,max_point_px,E,ms\n";
    for (const Row& r : rows)
      csv << r.frame << ',' << r.tracked << ',' << aam::TrackStateName(r.state) << ','
          << (r.tracked ? r.error : -1) << ',' << (r.tracked ? r.max_point : -1) << ',' << r.fit_error << ','
          << r.ms << "\n";
    if (!csv) throw aam::Error(c.csv_path + ": write failed");
    std::printf("wrote %s\n", c.csv_path.c_str());
  }
  if (!c.ced_path.empty()) {
    WriteCedPlot(c.ced_path, {{"tracker", all_errors}}, 15, 1, "mean point error (px)",
                 "talking face, frames " + frames_text + " (trained on " + train_text + ")");
    std::printf("wrote %s\n", c.ced_path.c_str());
  }
  return 0;
}

// ---------------------------------------------------------------------------
// synth

int RunSynth(int argc, char** argv) {
  Common c;
  aam::synth::CassetteOptions so;
  for (aam::tools::ArgList args(argc, argv, 2); args.Next();) {
    if (args.Is("--frames")) so.frames = ParseInt(args.arg(), args.Value(), 1, 100000);
    else if (args.Is("--data") || !ParseCommon(args, c))
      throw UsageError("synth: unknown option or argument '" + args.arg() + "'");
  }
  so.seed = c.seed;
  CheckOutputs(c);
  std::printf("aam-eval synth: cassette, %d training views, %d frames, seed %u\n", so.train_views, so.frames,
              so.seed);
  std::fflush(stdout);

  aam::TrainingSet training;
  const std::vector<aam::synth::SyntheticImage> views = aam::synth::RenderCassetteTrainingSet(so);
  for (size_t i = 0; i < views.size(); ++i)
    training.samples.push_back({"cassette_" + std::to_string(i), views[i].image, views[i].points});
  training.topology = aam::synth::CassetteTopology();
  aam::BuildOptions bo = c.build;
  bo.predictor = c.predictor;
  bo.threads = c.threads;
  bo.seed = c.seed;
  const aam::Model model = BuildTimed(training, bo, c);

  std::vector<aam::synth::SyntheticImage> frames;
  frames.reserve(static_cast<size_t>(so.frames));
  for (int i = 0; i < so.frames; ++i) frames.push_back(aam::synth::RenderCassetteFrame(so, i));
  aam::ImagePyramid pyramid;

  // (a) Algorithm 1 alone on every 10th frame.
  {
    aam::InitOptions io;
    io.threads = c.threads;
    const aam::Initialiser initialiser(model, io);
    std::vector<double> errors, ms;
    int tried = 0, found = 0;
    for (int i = 0; i < so.frames; i += 10) {
      if (frames[static_cast<size_t>(i)].points.cols() == 0) continue;
      ++tried;
      pyramid.Build(frames[static_cast<size_t>(i)].image, model.num_levels(), model.channels());
      aam::tools::Stopwatch clock;
      const std::vector<aam::FitResult> r = initialiser.Detect(pyramid);
      ms.push_back(1000 * clock.Seconds());
      if (r.empty()) continue;
      ++found;
      errors.push_back(MeanPointError(r[0].shape_in_image, frames[static_cast<size_t>(i)].points));
    }
    std::printf("(a) Algorithm 1 on every 10th frame: found %d/%d (%s), point error mean %.2f px, max %.2f px; "
                "%.1f ms/detection median (%d threads, %d configurations)\n",
                found, tried, Percent(tried ? static_cast<double>(found) / tried : 0).c_str(), Mean(errors),
                Max(errors), Median(ms), aam::EffectiveThreads(c.threads),
                initialiser.NumConfigurations(aam::synth::kQcifWidth, aam::synth::kQcifHeight, io));
  }
  // (b) Tracking the whole sequence with the default tracker.
  {
    aam::Tracker tracker(model);
    std::vector<double> errors, ms;
    int losses = 0, present = 0;
    for (const aam::synth::SyntheticImage& f : frames) {
      aam::tools::Stopwatch clock;
      const std::vector<aam::TrackedObject>& objects = tracker.Process(f.image);
      ms.push_back(1000 * clock.Seconds());
      if (f.points.cols() == 0) continue;
      ++present;
      const aam::TrackedObject* best = nullptr;
      for (const aam::TrackedObject& o : objects)
        if (o.state != aam::TrackState::kLost) {
          best = &o;
          break;
        }
      if (!best) {
        ++losses;
        continue;
      }
      errors.push_back(MeanPointError(best->fit.shape_in_image, f.points));
    }
    std::printf("(b) tracking %zu frames (default tracker): losses %d of %d frames with the object, "
                "point error mean %.2f px, max %.2f px; %.2f ms/frame mean, %.2f median\n",
                frames.size(), losses, present, Mean(errors), Max(errors), Mean(ms), Median(ms));
  }
  // (c) Convergence from the true pose perturbed by up to +-10 % in x, y
  // (of the object's box) and scale.
  {
    constexpr double kPerturb = 0.10;
    constexpr double kSuccessPx = 1.0;
    constexpr int kTrialsPerFrame = 10;
    const aam::Fitter fitter(model);
    aam::FitWorkspace workspace;
    aam::FitResult result;
    std::mt19937 rng(c.seed * 7919u + 17u);
    std::uniform_real_distribution<double> u(-kPerturb, kPerturb);
    std::vector<double> errors;
    for (int i = 0; i < so.frames; i += 10) {
      const aam::synth::SyntheticImage& f = frames[static_cast<size_t>(i)];
      if (f.points.cols() == 0) continue;
      pyramid.Build(f.image, model.num_levels(), model.channels());
      const aam::FitState truth = aam::StartFromShape(model, f.points);
      const aam::Box box = aam::BoundingBox(f.points);
      const double cx = box.x + 0.5 * box.width, cy = box.y + 0.5 * box.height;
      for (int t = 0; t < kTrialsPerFrame; ++t) {
        const double dx = u(rng) * box.width, dy = u(rng) * box.height, s = 1 + u(rng);
        const aam::Similarity about_centre{s, 0, cx - s * cx + dx, cy - s * cy + dy};
        aam::FitState start = truth;
        start.image_from_model = about_centre * truth.image_from_model;
        fitter.Fit(pyramid, start, workspace, &result);
        errors.push_back(MeanPointError(result.shape_in_image, f.points));
      }
    }
    std::printf("(c) convergence from +-%.0f %% perturbations of x, y and scale (%zu trials): %s within %.0f px, "
                "median error %.2f px\n",
                100 * kPerturb, errors.size(), Percent(FractionBelow(errors, std::nextafter(kSuccessPx, 2.0))).c_str(),
                kSuccessPx, Median(errors));
  }
  return 0;
}

int Run(int argc, char** argv) {
  if (argc < 2) throw UsageError("no subcommand given (imm, talking or synth)");
  const std::string sub = argv[1];
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    }
  }
  if (sub == "imm") return RunImm(argc, argv);
  if (sub == "talking") return RunTalking(argc, argv);
  if (sub == "synth") return RunSynth(argc, argv);
  throw UsageError("unknown subcommand '" + sub + "' (expected imm, talking or synth)");
}

}  // namespace

int main(int argc, char** argv) { return aam::tools::RunMain(kTool, Run, argc, argv); }
