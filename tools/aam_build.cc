// aam-build: builds an Active Appearance Model from annotated images and
// writes it with Model::Save.

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "aam/error.h"
#include "aam/model_builder.h"
#include "tool_common.h"

namespace {

namespace fs = std::filesystem;
using aam::tools::ParseDouble;
using aam::tools::ParseInt;
using aam::tools::UsageError;

constexpr char kTool[] = "aam-build";
constexpr char kUsage[] =
    "usage: aam-build [options] --out MODEL INPUT...\n"
    "\n"
    "Builds an Active Appearance Model from annotated images. Each INPUT is an image\n"
    "or a directory (its .jpg/.jpeg/.png/.bmp/.pgm/.ppm files, sorted); an image's\n"
    "landmarks are the .asf or .pts file beside it with the same stem. Images may\n"
    "have at most 50 megapixels (a larger one is refused from its header).\n"
    "\n"
    "  --out MODEL              model file to write (atomically)\n"
    "  --name NAME              the object class, e.g. face: the roi-type of aamtrack's\n"
    "                           boxes; letters, digits, _ . - (default aam)\n"
    "  --levels N               pyramid levels, 1-6 (default: from the object's size,\n"
    "                           as many as keep 400 texture pixels and a 10-px radius\n"
    "                           at the coarsest, at most 4)\n"
    "  --shape-variance F       fraction of shape variance kept, (0, 1] (default:\n"
    "                           automatic, the modes that move the landmarks by at least\n"
    "                           --shape-mode-px)\n"
    "  --shape-mode-px P        the automatic choice: keep the shape modes whose standard\n"
    "                           deviation moves the landmarks by >= P px, RMS at the\n"
    "                           training images' mean size (default 0.3)\n"
    "  --texture-variance F     fraction of texture variance kept (default 0.95)\n"
    "  --combined-variance F    fraction of combined variance kept (default 0.95)\n"
    "  --shape-modes N, --texture-modes N, --combined-modes N\n"
    "                           at most N modes of each, after the fractions; 0 = no\n"
    "                           cap (defaults 0, 0 and 6: more combined modes shrink\n"
    "                           the fit's convergence range)\n"
    "  --colour                 model the texture in colour (BGR) instead of grey\n"
    "  --predictor P            regression | jacobian (default jacobian)\n"
    "  --surface S              auto | hull | annotated: the triangulated model surface\n"
    "                           (default auto: the annotated outline when the .asf has\n"
    "                           closed outer paths, else the convex hull)\n"
    "  --reference-scale F      reference frame size / mean object size, 0.05-8\n"
    "                           (default: the largest <= 1 within the texture budget)\n"
    "  --texture-budget N       texture pixels of the level-0 reference frame that the\n"
    "                           default reference scale keeps within (default 8000)\n"
    "  --threads N              worker threads, 0 = all cores (default 0)\n"
    "  --seed N                 seed of the perturbation experiments (default 1)\n"
    "  --exclude PATTERN        drop images whose file name contains PATTERN; repeatable\n"
    "                           (e.g. --exclude 25- to hold out IMM person 25)\n"
    "  --train-list FILE        read further INPUTs from FILE, one per line ('#' starts a\n"
    "                           comment; relative paths are relative to FILE's directory)\n"
    "  --stride N               keep every Nth image (after --exclude), default 1\n"
    "  --help                   show this text\n"
    "\n"
    "Prints the model summary (as aam-info) and the build time. Exit status 0 on\n"
    "success, 1 on any error.\n";

// A fraction as a percentage with one decimal, e.g. "79.9 %".
std::string Percent1(double fraction) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f %%", 100 * fraction);
  return buf;
}

// Says where a mode cap (--combined-modes, --texture-modes) kept less than
// the variance fraction asked for: the levels it bound at and what they kept.
void PrintCapBinding(const aam::ModelSummary& summary, const char* what, const char* flag, int cap,
                     double fraction, std::vector<double> aam::ModelSummary::Level::*variance) {
  if (cap <= 0) return;
  std::string capped;
  for (size_t l = 0; l < summary.levels.size(); ++l) {
    double kept = 0;
    for (double v : summary.levels[l].*variance) kept += v;
    if (kept < fraction - 1e-9) capped += (capped.empty() ? "" : ", ") + std::to_string(l) + " (" + Percent1(kept) + ")";
  }
  if (capped.empty()) return;
  std::printf("chosen: at most %d %s mode%s, so the variance kept is below %g %% at level%s %s (%s 0 lifts the cap)\n",
              cap, what, cap == 1 ? "" : "s", 100 * fraction, capped.find(',') == std::string::npos ? "" : "s",
              capped.c_str(), flag);
}

std::vector<std::string> ReadTrainList(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw aam::Error(path + ": cannot open training list");
  const fs::path dir = fs::path(path).parent_path();
  std::vector<std::string> inputs;
  std::string line;
  while (std::getline(in, line)) {
    const size_t hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    const size_t b = line.find_first_not_of(" \t\r");
    if (b == std::string::npos) continue;
    const size_t e = line.find_last_not_of(" \t\r");
    fs::path p = line.substr(b, e - b + 1);
    inputs.push_back(p.is_absolute() || dir.empty() ? p.string() : (dir / p).string());
  }
  if (inputs.empty()) throw aam::Error(path + ": training list names no inputs");
  return inputs;
}

int Run(int argc, char** argv) {
  aam::BuildOptions options;
  options.threads = 0;
  std::string out_path;
  std::vector<std::string> inputs, excludes, lists;
  int stride = 1;
  for (aam::tools::ArgList args(argc, argv); args.Next();) {
    const std::string& a = args.arg();
    if (args.Is("--help") || args.Is("-h")) {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (args.Is("--out")) {
      out_path = args.Value();
    } else if (args.Is("--name")) {
      options.name = args.Value();
      if (const std::string problem = aam::ModelNameProblem(options.name); !problem.empty())
        throw UsageError("--name: '" + options.name + "' " + problem);
    } else if (args.Is("--levels")) {
      options.levels = ParseInt(a, args.Value(), 1, 6);
    } else if (args.Is("--shape-variance")) {
      options.shape_variance = ParseDouble(a, args.Value(), 1e-6, 1);
    } else if (args.Is("--shape-mode-px")) {
      options.shape_mode_px = ParseDouble(a, args.Value(), 1e-3, 100);
    } else if (args.Is("--texture-variance")) {
      options.texture_variance = ParseDouble(a, args.Value(), 1e-6, 1);
    } else if (args.Is("--combined-variance")) {
      options.combined_variance = ParseDouble(a, args.Value(), 1e-6, 1);
    } else if (args.Is("--shape-modes")) {
      options.max_shape_modes = ParseInt(a, args.Value(), 0, 10000);
    } else if (args.Is("--texture-modes")) {
      options.max_texture_modes = ParseInt(a, args.Value(), 0, 10000);
    } else if (args.Is("--combined-modes")) {
      options.max_combined_modes = ParseInt(a, args.Value(), 0, 10000);
    } else if (args.Is("--colour") || args.Is("--color")) {
      options.colour = true;
    } else if (args.Is("--predictor")) {
      const std::string v = args.Value();
      if (v == "regression") options.predictor = aam::Predictor::kRegression;
      else if (v == "jacobian") options.predictor = aam::Predictor::kJacobian;
      else throw UsageError("--predictor: expected regression or jacobian, got '" + v + "'");
    } else if (args.Is("--surface")) {
      const std::string v = args.Value();
      if (v == "auto") options.surface = aam::ModelSurface::kAuto;
      else if (v == "hull") options.surface = aam::ModelSurface::kConvexHull;
      else if (v == "annotated") options.surface = aam::ModelSurface::kAnnotated;
      else throw UsageError("--surface: expected auto, hull or annotated, got '" + v + "'");
    } else if (args.Is("--reference-scale")) {
      options.reference_scale = ParseDouble(a, args.Value(), 0.05, 8);
    } else if (args.Is("--texture-budget")) {
      options.texture_pixel_budget = ParseInt(a, args.Value(), 400, 4000000);
    } else if (args.Is("--threads")) {
      options.threads = ParseInt(a, args.Value(), 0, 256);
    } else if (args.Is("--seed")) {
      options.seed = static_cast<uint32_t>(ParseInt(a, args.Value(), 0, 1000000000));
    } else if (args.Is("--exclude")) {
      excludes.push_back(args.Value());
      if (excludes.back().empty()) throw UsageError("--exclude: the pattern is empty");
    } else if (args.Is("--train-list")) {
      lists.push_back(args.Value());
    } else if (args.Is("--stride")) {
      stride = ParseInt(a, args.Value(), 1, 1000000);
    } else if (args.IsOption()) {
      throw UsageError("unknown option '" + a + "'");
    } else {
      inputs.push_back(a);
    }
  }
  if (out_path.empty()) throw UsageError("--out MODEL is required");
  aam::tools::CheckOutputDirectory("--out", out_path);
  options.Validate();
  for (const std::string& list : lists)
    for (std::string& input : ReadTrainList(list)) inputs.push_back(std::move(input));
  if (inputs.empty()) throw UsageError("no INPUT images or directories given");

  std::vector<std::string> images;
  int excluded = 0;
  for (const std::string& image : aam::tools::ExpandImageInputs(inputs)) {
    const std::string name = fs::path(image).filename().string();
    bool drop = false;
    for (const std::string& pattern : excludes) drop = drop || name.find(pattern) != std::string::npos;
    if (drop) {
      ++excluded;
      continue;
    }
    images.push_back(image);
  }
  std::vector<std::string> kept;
  for (size_t i = 0; i < images.size(); i += static_cast<size_t>(stride)) kept.push_back(images[i]);
  if (kept.size() < 2)
    throw aam::Error("model building needs at least two images; " + std::to_string(kept.size()) +
                     " left after --exclude (" + std::to_string(excluded) + " dropped) and --stride");

  aam::tools::Stopwatch load_clock;
  const aam::TrainingSet training = aam::LoadTrainingSet(kept);
  std::printf("%s: loaded %zu annotated images (%lld points each; %d excluded) in %.1f s\n", kTool,
              training.samples.size(), static_cast<long long>(training.samples[0].points.cols()),
              excluded, load_clock.Seconds());
  std::fflush(stdout);

  aam::tools::Stopwatch build_clock;
  aam::tools::ProgressBar bar("building");
  const aam::Model model =
      aam::BuildModel(training, options, [&](const std::string& stage, double f) { bar.Update(stage, f); });
  bar.Done();
  const double build_seconds = build_clock.Seconds();
  model.Save(out_path);

  aam::tools::PrintModelSummary(stdout, model.Summary());
  // What the builder chose where the options left it to it.
  const aam::ModelSummary summary = model.Summary();
  if (options.levels == 0 || options.reference_scale == 0) {
    std::printf("chosen:");
    if (options.reference_scale == 0)
      std::printf(" reference frame %dx%d (%d texture pixels, budget %d)", summary.levels[0].reference_width,
                  summary.levels[0].reference_height, summary.levels[0].texture_pixels, options.texture_pixel_budget);
    if (options.levels == 0) std::printf("%s %d levels", options.reference_scale == 0 ? ";" : "", model.num_levels());
    std::printf(" (--reference-scale, --texture-budget and --levels override)\n");
  }
  PrintCapBinding(summary, "combined", "--combined-modes", options.max_combined_modes, options.combined_variance,
                  &aam::ModelSummary::Level::combined_variance);
  const size_t shape_modes = summary.shape_variance.size();
  if (options.max_shape_modes > 0 && shape_modes == static_cast<size_t>(options.max_shape_modes))
    std::printf("chosen: %zu shape mode%s, the --shape-modes cap\n", shape_modes, shape_modes == 1 ? "" : "s");
  else if (options.shape_variance == 0)
    std::printf("chosen: %zu shape mode%s, those that move the landmarks by >= %g px (--shape-variance and "
                "--shape-mode-px override; the largest when none does)\n",
                shape_modes, shape_modes == 1 ? "" : "s", options.shape_mode_px);
  PrintCapBinding(summary, "texture", "--texture-modes", options.max_texture_modes, options.texture_variance,
                  &aam::ModelSummary::Level::texture_variance);
  const int threads = aam::EffectiveThreads(options.threads);
  std::printf("build time: %.1f s (%zu images, %d thread%s); wrote %s\n", build_seconds,
              training.samples.size(), threads, threads == 1 ? "" : "s", out_path.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return aam::tools::RunMain(kTool, Run, argc, argv); }
