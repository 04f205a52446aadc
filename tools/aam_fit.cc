// aam-fit: fits a model to one image (section 2.4 of the paper), started
// automatically (Algorithm 1), from a box or from a shape.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "aam/annotation_io.h"
#include "aam/error.h"
#include "aam/fitter.h"
#include "aam/initialiser.h"
#include "aam/model.h"
#include "tool_common.h"

namespace {

using aam::tools::UsageError;

constexpr char kTool[] = "aam-fit";
constexpr int kExitNotFound = 2;
constexpr char kUsage[] =
    "usage: aam-fit --model MODEL [--init auto|box:X,Y,W,H|shape:FILE.pts]\n"
    "               [--box-search] [--refine N] [--refine-prior W] [--refine-polish N]\n"
    "               [--out OUT.pts] [--overlay OUT.png] [--max-iterations N] IMAGE\n"
    "\n"
    "Fits MODEL to IMAGE coarse to fine and prints the fit error E/m, the quality\n"
    "threshold, the iterations per level and why the search stopped.\n"
    "\n"
    "  --model MODEL         model file (aam-build), or a shipped model's name (face)\n"
    "  --init auto           search the whole image with Algorithm 1 (default)\n"
    "  --init box:X,Y,W,H    start from the mean shape placed in this box (pixels)\n"
    "  --init shape:F.pts    start from the landmarks in F.pts (pixels)\n"
    "  --box-search          with --init box: Algorithm 1 narrowed to the box (its\n"
    "                        positions, scales and modes) instead of one fit from it;\n"
    "                        slower, far more accurate on unseen faces (README)\n"
    "  --refine N            finish with at most N iterations of the project-out stage\n"
    "                        at level 0 (pose and shape alone; default 20, 0 = off)\n"
    "  --refine-prior W      weight of its Gaussian shape prior (default 100; both\n"
    "                        chosen by cross-validation on the IMM faces, README)\n"
    "  --refine-polish N     after the stage's inverse-compositional iterations, at\n"
    "                        most N steps along the image's own gradient (default 4)\n"
    "  --out OUT.pts         write the fitted landmarks (ibug .pts, image pixels)\n"
    "  --overlay OUT.png     write the image with the fitted mesh and points\n"
    "  --max-iterations N    iterations per pyramid level (default 20)\n"
    "  --threads N           threads of the automatic search, 0 = all cores (default 0)\n"
    "  --help                show this text\n"
    "\n"
    "IMAGE may have at most 50 megapixels (8K UHD 7680x4320 fits); a larger one\n"
    "is refused from its header, before it is decoded.\n"
    "\n"
    "Exit status: 0 when the fit passed the model's quality threshold, 2 when no\n"
    "object passed it (nothing is written then), 1 on any error.\n";

enum class InitKind { kAuto, kBox, kShape };

void PrintResult(const aam::FitResult& r) {
  std::printf("error E/m %.5g, threshold %.5g: %s\n", r.error, r.error_threshold,
              r.passed_quality ? "passed" : "failed");
  std::printf("iterations per level:");
  for (size_t l = r.iterations_per_level.size(); l-- > 0;) std::printf(" L%zu=%d", l, r.iterations_per_level[l]);
  std::printf(" (total %d), termination %s\n", r.total_iterations(), aam::TerminationName(r.termination));
  const aam::Similarity& p = r.state.image_from_model;
  std::printf("pose: scale %.2f px/unit, rotation %.1f deg, centre (%.1f, %.1f)\n", p.scale(),
              p.rotation() * 180 / 3.14159265358979323846, p.tx, p.ty);
}

int Run(int argc, char** argv) {
  std::string model_path, image_path, out_pts, overlay_path, init = "auto";
  aam::FitOptions fit_options;
  // The project-out stage is on: with its polish it costs about 1.3 ms on
  // a face and takes the IMM faces from 0.065 to 0.054 and cassette frames
  // from 0.061 to 0.042 px (models/README.md; tools_test
  // FitsDefaultProjectOutStageLowersTheError).
  fit_options.refine_iterations = 20;
  fit_options.refine_shape_prior = 100;
  int threads = 0;
  bool box_search = false;
  for (aam::tools::ArgList args(argc, argv); args.Next();) {
    if (args.Is("--help") || args.Is("-h")) {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (args.Is("--model")) {
      model_path = args.Value();
    } else if (args.Is("--init")) {
      init = args.Value();
    } else if (args.Is("--out")) {
      out_pts = args.Value();
    } else if (args.Is("--overlay")) {
      overlay_path = args.Value();
    } else if (args.Is("--max-iterations")) {
      fit_options.max_iterations = aam::tools::ParseInt(args.arg(), args.Value(), 0, 10000);
    } else if (args.Is("--threads")) {
      threads = aam::tools::ParseInt(args.arg(), args.Value(), 0, 256);
    } else if (args.Is("--box-search")) {
      box_search = true;
    } else if (args.Is("--refine")) {
      fit_options.refine_iterations = aam::tools::ParseInt(args.arg(), args.Value(), 0, 1000);
    } else if (args.Is("--refine-prior")) {
      fit_options.refine_shape_prior = aam::tools::ParseDouble(args.arg(), args.Value(), 0, 1e6);
    } else if (args.Is("--refine-polish")) {
      fit_options.refine_polish_iterations = aam::tools::ParseInt(args.arg(), args.Value(), 0, 1000);
    } else if (args.IsOption()) {
      throw UsageError("unknown option '" + args.arg() + "'");
    } else if (!image_path.empty()) {
      throw UsageError("expected one IMAGE, got '" + image_path + "' and '" + args.arg() + "'");
    } else {
      image_path = args.arg();
    }
  }
  if (model_path.empty()) throw UsageError("--model MODEL is required");
  if (image_path.empty()) throw UsageError("no IMAGE given");
  InitKind kind;
  aam::Box box;
  std::string shape_path;
  if (init == "auto") {
    kind = InitKind::kAuto;
  } else if (init.rfind("box:", 0) == 0) {
    kind = InitKind::kBox;
    box = aam::tools::ParseBox("--init box", init.substr(4));
  } else if (init.rfind("shape:", 0) == 0) {
    kind = InitKind::kShape;
    shape_path = init.substr(6);
    if (shape_path.empty()) throw UsageError("--init shape: needs a .pts file name");
  } else {
    throw UsageError("--init: expected auto, box:X,Y,W,H or shape:FILE.pts, got '" + init + "'");
  }
  if (box_search && kind != InitKind::kBox) throw UsageError("--box-search needs --init box:X,Y,W,H");
  if (!out_pts.empty()) aam::tools::CheckOutputDirectory("--out", out_pts);
  if (!overlay_path.empty()) aam::tools::CheckOutputDirectory("--overlay", overlay_path);
  fit_options.Validate();

  const aam::Model model = aam::Model::Load(aam::ResolveModelPath(model_path));
  const cv::Mat image = aam::tools::ReadImage(image_path);
  aam::ImagePyramid pyramid;
  pyramid.Build(image, model.num_levels(), model.channels());
  const aam::Fitter fitter(model, fit_options);
  aam::FitWorkspace workspace;
  aam::FitResult result;
  aam::tools::Stopwatch clock;
  if (kind == InitKind::kAuto || box_search) {
    aam::InitOptions init_options;
    init_options.threads = threads;
    aam::SearchArea area;
    if (box_search) area.region = box;
    const aam::Initialiser initialiser(model, init_options, fit_options);
    std::printf("initialiser: %d search configurations over %dx%d\n",
                initialiser.NumConfigurations(image.cols, image.rows, init_options, area), image.cols, image.rows);
    const std::vector<aam::FitResult> found = initialiser.Detect(pyramid, area);
    if (found.empty()) {
      std::printf("search time %.1f ms\n", 1000 * clock.Seconds());
      std::fprintf(stderr,
                   "%s: no object passed the quality threshold (threshold=%.5g; Algorithm 1 found no "
                   "candidate that passed)\n",
                   kTool, model.Summary().levels[0].fit_error_threshold * fit_options.quality_factor);
      return kExitNotFound;
    }
    // Algorithm 1 ends with a short refinement; finish with the full search.
    fitter.Fit(pyramid, found[0].state, workspace, &result);
  } else {
    aam::FitState start;
    if (kind == InitKind::kBox) {
      start = aam::StartFromBox(model, box);
    } else {
      const aam::Annotation a = aam::ReadPts(shape_path);
      if (a.points.cols() != model.num_points())
        throw aam::Error(shape_path + ": has " + std::to_string(a.points.cols()) + " points, " + model_path +
                         " has " + std::to_string(model.num_points()));
      // Said here, naming the file: a start shape without a size has no pose.
      const aam::Box extent = aam::BoundingBox(a.points);
      if (!(std::max(extent.width, extent.height) > 0))
        throw aam::Error(shape_path + ": the shape's points coincide (zero size): cannot start a fit from it");
      if (!std::isfinite(extent.width) || !std::isfinite(extent.height))
        throw aam::Error(shape_path + ": the shape's size is not finite: cannot start a fit from it");
      start = aam::StartFromShape(model, a.points);
    }
    fitter.Fit(pyramid, start, workspace, &result);
  }
  const double ms = 1000 * clock.Seconds();
  PrintResult(result);
  std::printf("fit time %.1f ms\n", ms);
  if (!result.passed_quality) {
    std::fprintf(stderr, "%s: no object passed the quality threshold (E=%.5g, threshold=%.5g)\n", kTool,
                 result.error, result.error_threshold);
    return kExitNotFound;
  }
  if (!out_pts.empty()) {
    aam::WritePts(out_pts, result.shape_in_image);
    std::printf("wrote %s\n", out_pts.c_str());
  }
  if (!overlay_path.empty()) {
    cv::Mat overlay = aam::tools::ToBgr(image);
    const int thickness = std::max(1, image.cols / 500);
    aam::tools::DrawMesh(overlay, result.shape_in_image, model.triangles(), cv::Scalar(60, 220, 60), thickness);
    aam::tools::DrawPoints(overlay, result.shape_in_image, cv::Scalar(0, 0, 255), thickness + 1);
    aam::tools::WriteImage(overlay_path, overlay);
    std::printf("wrote %s\n", overlay_path.c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return aam::tools::RunMain(kTool, Run, argc, argv); }
