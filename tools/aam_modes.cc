// aam-modes: pictures of the first combined modes of a model at -3, 0 and
// +3 standard deviations: the appearance (Eq. (7)-(8)) in the reference
// frame with its mesh, and the shape alone.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "aam/model.h"
#include "tool_common.h"

namespace {

namespace fs = std::filesystem;
using aam::tools::UsageError;

constexpr char kTool[] = "aam-modes";
constexpr char kUsage[] =
    "usage: aam-modes MODEL --out DIR [--modes N] [--level L]\n"
    "\n"
    "Writes PNG pictures of the first N combined modes of MODEL at -3 sd, the mean\n"
    "and +3 sd: DIR/mode_NN.png has the appearance (texture in the reference frame\n"
    "with the instance mesh drawn on top) in its top row and the shape alone (mesh\n"
    "on white, the mean shape in grey behind it) in its bottom row;\n"
    "DIR/overview.png stacks all modes.\n"
    "\n"
    "  --out DIR     output directory (created)\n"
    "  --modes N     number of modes (default 3; at most the model's)\n"
    "  --level L     pyramid level (default 0 = full resolution)\n"
    "  --help        show this text\n";

constexpr double kSigmas[3] = {-3.0, 0.0, 3.0};
constexpr const char* kSigmaLabels[3] = {"-3 sd", "mean", "+3 sd"};
constexpr int kTargetPanelPx = 260;  // panels are upscaled to about this size
constexpr int kHeaderPx = 30;
constexpr int kGapPx = 4;

const cv::Scalar kMeshOnTexture(60, 220, 60);
const cv::Scalar kMeshOnWhite(40, 40, 40);
const cv::Scalar kMeanOnWhite(190, 190, 190);

// The appearance at parameters c, upscaled by `zoom`, with the instance
// mesh in reference pixels (ref_pixel = ref_scale * model + ref_offset).
cv::Mat AppearancePanel(const aam::Model& model, int level, const Eigen::VectorXd& c, int zoom) {
  cv::Mat texture = aam::tools::ToBgr(model.RenderInstance(level, c));
  cv::Mat panel;
  cv::resize(texture, panel, cv::Size(), zoom, zoom, cv::INTER_LINEAR);
  const aam::Shape in_ref = model.ReferenceShapeInstance(level, c);
  // Pixel centres: x_panel = zoom * (x_ref + 0.5) - 0.5 under cv::resize.
  aam::Shape in_panel = ((in_ref.array() + 0.5) * zoom - 0.5).matrix();
  aam::tools::DrawMesh(panel, in_panel, model.triangles(), kMeshOnTexture, 1);
  return panel;
}

struct Frame {  // panel_from_model for the shape panels of one mode
  double scale = 1, ox = 0, oy = 0;
};

// One mapping for the three shapes of a mode so that they compare directly.
Frame FitShapes(const std::vector<aam::Shape>& shapes, cv::Size size) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const aam::Shape& s : shapes) {
    x0 = std::min(x0, s.row(0).minCoeff());
    x1 = std::max(x1, s.row(0).maxCoeff());
    y0 = std::min(y0, s.row(1).minCoeff());
    y1 = std::max(y1, s.row(1).maxCoeff());
  }
  constexpr double kMargin = 12;
  const double scale = std::min((size.width - 2 * kMargin) / std::max(x1 - x0, 1e-9),
                                (size.height - 2 * kMargin - 16) / std::max(y1 - y0, 1e-9));
  Frame f;
  f.scale = scale;
  f.ox = 0.5 * size.width - scale * 0.5 * (x0 + x1);
  f.oy = 0.5 * (size.height + 16) - scale * 0.5 * (y0 + y1);
  return f;
}

aam::Shape Apply(const Frame& f, const aam::Shape& s) {
  aam::Shape out = f.scale * s;
  out.row(0).array() += f.ox;
  out.row(1).array() += f.oy;
  return out;
}

cv::Mat ModePicture(const aam::Model& model, const aam::ModelSummary& summary, int level, int mode) {
  const int p = model.num_params(level);
  const double sigma = model.ParamSigma(level, mode);
  const aam::ModelSummary::Level& ls = summary.levels[static_cast<size_t>(level)];
  const int zoom = std::max(1, static_cast<int>(std::lround(static_cast<double>(kTargetPanelPx) /
                                                            std::max(ls.reference_width, ls.reference_height))));
  std::vector<cv::Mat> appearance;
  std::vector<aam::Shape> shapes;
  for (double k : kSigmas) {
    Eigen::VectorXd c = Eigen::VectorXd::Zero(p);
    c(mode) = k * sigma;
    appearance.push_back(AppearancePanel(model, level, c, zoom));
    shapes.push_back(model.ShapeInstance(level, c));
  }
  const cv::Size panel = appearance[0].size();
  const Frame frame = FitShapes(shapes, panel);
  const aam::Shape mean_in_panel = Apply(frame, shapes[1]);

  const int width = 3 * panel.width + 4 * kGapPx;
  cv::Mat out(kHeaderPx + 2 * panel.height + 3 * kGapPx, width, CV_8UC3, cv::Scalar(80, 80, 80));
  const double fraction = ls.combined_variance[static_cast<size_t>(mode)];
  char title[160];
  std::snprintf(title, sizeof title, "level %d, combined mode %d: %.1f %% of variance, sd %.3g", level,
                mode + 1, 100 * fraction, sigma);
  aam::tools::DrawLabel(out, title, cv::Point(kGapPx + 2, kHeaderPx - 9), 0.5);
  for (int j = 0; j < 3; ++j) {
    const int x = kGapPx + j * (panel.width + kGapPx);
    const cv::Rect top(x, kHeaderPx, panel.width, panel.height);
    appearance[static_cast<size_t>(j)].copyTo(out(top));
    aam::tools::DrawLabel(out, kSigmaLabels[j], cv::Point(x + 4, kHeaderPx + 16), 0.45);

    const cv::Rect bottom(x, kHeaderPx + panel.height + kGapPx, panel.width, panel.height);
    cv::Mat canvas(panel, CV_8UC3, cv::Scalar(255, 255, 255));
    if (j != 1) aam::tools::DrawMesh(canvas, mean_in_panel, model.triangles(), kMeanOnWhite, 1);
    const aam::Shape shape = Apply(frame, shapes[static_cast<size_t>(j)]);
    aam::tools::DrawMesh(canvas, shape, model.triangles(), kMeshOnWhite, 1);
    aam::tools::DrawPoints(canvas, shape, cv::Scalar(0, 0, 200), 2);
    cv::putText(canvas, std::string(kSigmaLabels[j]) + " (shape)", cv::Point(4, 14), cv::FONT_HERSHEY_SIMPLEX,
                0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    canvas.copyTo(out(bottom));
  }
  return out;
}

int Run(int argc, char** argv) {
  std::string model_path, out_dir;
  int modes = 3, level = 0;
  for (aam::tools::ArgList args(argc, argv); args.Next();) {
    if (args.Is("--help") || args.Is("-h")) {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (args.Is("--out")) {
      out_dir = args.Value();
    } else if (args.Is("--modes")) {
      modes = aam::tools::ParseInt(args.arg(), args.Value(), 1, 1000);
    } else if (args.Is("--level")) {
      level = aam::tools::ParseInt(args.arg(), args.Value(), 0, 100);
    } else if (args.IsOption()) {
      throw UsageError("unknown option '" + args.arg() + "'");
    } else if (!model_path.empty()) {
      throw UsageError("expected one MODEL, got '" + model_path + "' and '" + args.arg() + "'");
    } else {
      model_path = args.arg();
    }
  }
  if (model_path.empty()) throw UsageError("no MODEL given");
  if (out_dir.empty()) throw UsageError("--out DIR is required");

  const aam::Model model = aam::Model::Load(aam::ResolveModelPath(model_path));
  if (level >= model.num_levels())
    throw UsageError("--level: " + std::to_string(level) + " is not a level of " + model_path + " (it has " +
                     std::to_string(model.num_levels()) + ")");
  const int available = model.num_params(level);
  if (available == 0) throw aam::Error(model_path + ": level " + std::to_string(level) + " has no combined modes");
  if (modes > available) {
    std::fprintf(stderr, "%s: note: %s has only %d combined modes at level %d; showing all\n", kTool,
                 model_path.c_str(), available, level);
    modes = available;
  }
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) throw aam::Error(out_dir + ": cannot create directory: " + ec.message());

  const aam::ModelSummary summary = model.Summary();
  std::vector<cv::Mat> pictures;
  for (int i = 0; i < modes; ++i) {
    pictures.push_back(ModePicture(model, summary, level, i));
    char name[32];
    std::snprintf(name, sizeof name, "mode_%02d.png", i + 1);
    const std::string path = (fs::path(out_dir) / name).string();
    aam::tools::WriteImage(path, pictures.back());
    std::printf("wrote %s\n", path.c_str());
  }
  cv::Mat overview;
  cv::vconcat(pictures, overview);
  const std::string path = (fs::path(out_dir) / "overview.png").string();
  aam::tools::WriteImage(path, overview);
  std::printf("wrote %s (%d modes, level %d)\n", path.c_str(), modes, level);
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return aam::tools::RunMain(kTool, Run, argc, argv); }
