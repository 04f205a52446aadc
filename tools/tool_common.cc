#include "tool_common.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <set>
#include <system_error>
#include <utility>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "aam/image_io.h"
#include "mesh_drawing.h"

namespace aam::tools {

namespace fs = std::filesystem;

ProgressBar::ProgressBar(std::string label)
    : label_(std::move(label)), tty_(isatty(fileno(stderr)) != 0) {}

ProgressBar::~ProgressBar() { Done(); }

void ProgressBar::Update(const std::string& stage, double fraction) {
  if (!tty_) return;
  int permille = static_cast<int>(std::lround(1000 * std::clamp(fraction, 0.0, 1.0)));
  if (permille == last_permille_ && stage == last_stage_) return;
  last_permille_ = permille;
  last_stage_ = stage;
  constexpr int kWidth = 30;
  int filled = permille * kWidth / 1000;
  std::fprintf(stderr, "\r%s [%.*s%*s] %5.1f%% %-24.24s", label_.c_str(), filled,
               "##############################", kWidth - filled, "", permille / 10.0,
               stage.c_str());
  std::fflush(stderr);
}

void ProgressBar::Done() {
  if (tty_ && last_permille_ >= 0) std::fprintf(stderr, "\n");
  last_permille_ = -1;
}

int ReportError(const char* tool, const std::exception& e) {
  std::fprintf(stderr, "%s: error: %s\n", tool, e.what());
  if (dynamic_cast<const UsageError*>(&e) != nullptr)
    std::fprintf(stderr, "Try '%s --help'.\n", tool);
  return 1;
}

std::string ArgList::Value() {
  if (i_ + 1 >= argc_) throw UsageError(arg_ + " needs a value");
  return argv_[++i_];
}

double ParseDouble(const std::string& option, const std::string& text) {
  errno = 0;
  char* end = nullptr;
  double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || errno != 0 || !std::isfinite(v))
    throw UsageError(option + ": '" + text + "' is not a number");
  return v;
}

int ParseInt(const std::string& option, const std::string& text) {
  return ParseInt(option, text, -1000000000, 1000000000);
}

double ParseDouble(const std::string& option, const std::string& text, double lo, double hi) {
  const double v = ParseDouble(option, text);
  if (v < lo || v > hi) {
    char buf[160];
    std::snprintf(buf, sizeof buf, ": %s is out of range [%g, %g]", text.c_str(), lo, hi);
    throw UsageError(option + buf);
  }
  return v;
}

int ParseInt(const std::string& option, const std::string& text, int lo, int hi) {
  errno = 0;
  char* end = nullptr;
  const long v = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || end != text.c_str() + text.size() || (errno != 0 && errno != ERANGE))
    throw UsageError(option + ": '" + text + "' is not an integer");
  // An integer, but one outside the range (or beyond long): say so.
  if (errno == ERANGE || v < lo || v > hi)
    throw UsageError(option + ": " + text + " is out of range [" + std::to_string(lo) + ", " +
                     std::to_string(hi) + "]");
  return static_cast<int>(v);
}

namespace {

std::vector<std::string> Split(const std::string& text, char sep) {
  std::vector<std::string> out;
  size_t begin = 0;
  for (;;) {
    const size_t end = text.find(sep, begin);
    out.push_back(text.substr(begin, end == std::string::npos ? std::string::npos : end - begin));
    if (end == std::string::npos) return out;
    begin = end + 1;
  }
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace

Box ParseBox(const std::string& option, const std::string& text) {
  const std::vector<std::string> parts = Split(text, ',');
  if (parts.size() != 4) throw UsageError(option + ": expected X,Y,W,H, got '" + text + "'");
  Box b{ParseDouble(option, parts[0]), ParseDouble(option, parts[1]), ParseDouble(option, parts[2]),
        ParseDouble(option, parts[3])};
  if (!(b.width > 0 && b.height > 0))
    throw UsageError(option + ": the box width and height must be > 0, got '" + text + "'");
  return b;
}

std::vector<int> ParseIndexList(const std::string& option, const std::string& text) {
  const std::vector<std::string> items = Split(text, ',');
  std::vector<int> out;
  auto bad = [&](const std::string& why) {
    return UsageError(option + ": " + why + " in '" + text + "'");
  };
  for (size_t k = 0; k < items.size(); ++k) {
    const std::string& item = items[k];
    if (item == "...") {
      if (out.size() < 2 || k + 1 >= items.size() || items[k + 1] == "...")
        throw bad("'...' needs two numbers before it and one after it");
      const int step = out[out.size() - 1] - out[out.size() - 2];
      const int last = ParseInt(option, items[k + 1]);
      if (step == 0 || (last - out.back()) % step != 0 || (last - out.back()) / step <= 0)
        throw bad("'...' does not reach " + items[k + 1] + " in steps of " + std::to_string(step));
      for (int v = out.back() + step; v != last; v += step) out.push_back(v);
      continue;  // the item after "..." is added by the next iteration
    }
    const size_t dash = item.find('-', 1);
    if (dash != std::string::npos) {
      const int a = ParseInt(option, item.substr(0, dash));
      const int b = ParseInt(option, item.substr(dash + 1));
      if (a > b) throw bad("range " + item + " is empty");
      for (int v = a; v <= b; ++v) out.push_back(v);
    } else {
      out.push_back(ParseInt(option, item));
    }
  }
  for (int v : out)
    if (v < 0) throw bad("negative index " + std::to_string(v));
  return out;
}

std::vector<std::string> ExpandImageInputs(const std::vector<std::string>& inputs) {
  static const std::set<std::string> kExtensions = {".jpg", ".jpeg", ".png", ".bmp", ".pgm", ".ppm"};
  std::vector<std::string> images;
  for (const std::string& input : inputs) {
    std::error_code ec;
    const fs::file_status status = fs::status(input, ec);
    if (ec || !fs::exists(status)) throw Error(input + ": no such file or directory");
    if (!fs::is_directory(status)) {
      CheckRegularFile(input);  // before anything counts it as an image
      images.push_back(input);
      continue;
    }
    std::vector<std::string> found;
    for (fs::directory_iterator it(input, ec), end; !ec && it != end; it.increment(ec)) {
      std::error_code type_ec;
      if (it->is_regular_file(type_ec) && kExtensions.count(Lower(it->path().extension().string())))
        found.push_back(it->path().string());
    }
    if (ec) throw Error(input + ": cannot list directory: " + ec.message());
    if (found.empty())
      throw Error(input + ": directory holds no images (.jpg, .jpeg, .png, .bmp, .pgm, .ppm)");
    std::sort(found.begin(), found.end());
    images.insert(images.end(), found.begin(), found.end());
  }
  return images;
}

cv::Mat ReadImage(const std::string& path, bool grey) {
  return aam::ReadImage(path, grey ? cv::IMREAD_GRAYSCALE : cv::IMREAD_COLOR);
}

void CheckRegularFile(const std::string& path) {
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (fs::is_regular_file(status)) return;
  if (ec || !fs::exists(status)) throw Error(path + ": no such file");
  if (fs::is_directory(status)) throw Error(path + ": is a directory");
  throw Error(path + ": is not a regular file" + (fs::is_fifo(status) ? " (a FIFO)" : ""));
}

void WriteImage(const std::string& path, const cv::Mat& image) {
  bool ok = false;
  try {
    ok = cv::imwrite(path, image);
  } catch (const cv::Exception& e) {
    throw Error(path + ": cannot write image: " + e.what());
  }
  if (!ok) throw Error(path + ": cannot write image");
}

void CheckOutputDirectory(const std::string& option, const std::string& path) {
  const fs::path parent = fs::path(path).parent_path();
  if (parent.empty()) return;
  std::error_code ec;
  if (!fs::is_directory(parent, ec))
    throw UsageError(option + ": directory " + parent.string() + " of " + path + " does not exist");
}

namespace {

constexpr double kPi = 3.14159265358979323846;

double Sum(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s;
}

// "  12.3 8.1 5.0 ... (first k of n)" for the leading modes of a PCA.
void PrintLeadingModes(std::FILE* out, const char* what, const std::vector<double>& fractions) {
  constexpr size_t kShown = 6;
  std::fprintf(out, "  %-9s %3zu modes, %5.1f %% of variance:", what, fractions.size(),
               100 * Sum(fractions));
  double cum = 0;
  for (size_t i = 0; i < fractions.size() && i < kShown; ++i) {
    cum += fractions[i];
    std::fprintf(out, " %.1f", 100 * fractions[i]);
  }
  if (fractions.size() > kShown) std::fprintf(out, " ...");
  std::fprintf(out, " %%");
  if (!fractions.empty())
    std::fprintf(out, " (first %zu: %.1f %%)", std::min(kShown, fractions.size()), 100 * cum);
  std::fprintf(out, "\n");
}

}  // namespace

void PrintModelSummary(std::FILE* out, const ModelSummary& s) {
  std::fprintf(out, "model: %d points, %d triangles, %d training samples, %s (%d channel%s)\n",
               s.num_points, s.num_triangles, s.num_samples, s.channels == 3 ? "colour" : "grey",
               s.channels, s.channels == 1 ? "" : "s");
  std::fprintf(out, "  class %s (aamtrack's roi-type)\n", s.name.c_str());
  std::fprintf(out, "  predictor %s, Ws = %.4g (Eq. 6), mean object size %.1f px (RMS radius)\n",
               PredictorName(s.predictor), s.ws, s.mean_size);
  std::fprintf(out, "shape model: %zu modes, %.1f %% of variance\n", s.shape_variance.size(),
               100 * Sum(s.shape_variance));
  double cum = 0;
  for (size_t i = 0; i < s.shape_variance.size(); ++i) {
    cum += s.shape_variance[i];
    std::fprintf(out, "  mode %2zu: %5.1f %%  (cumulative %5.1f %%), %.2f px\n", i + 1,
                 100 * s.shape_variance[i], 100 * cum, i < s.shape_mode_px.size() ? s.shape_mode_px[i] : 0.0);
  }
  for (size_t l = 0; l < s.levels.size(); ++l) {
    const ModelSummary::Level& lv = s.levels[l];
    std::fprintf(out, "level %zu: reference frame %dx%d px, %d texture pixels\n", l,
                 lv.reference_width, lv.reference_height, lv.texture_pixels);
    PrintLeadingModes(out, "texture", lv.texture_variance);
    PrintLeadingModes(out, "combined", lv.combined_variance);
    std::fprintf(out, "  fit-error threshold E/m = %.4g\n", lv.fit_error_threshold);
    std::fprintf(out,
                 "  convergence range: translation %.0f %% of RMS radius, scale %.0f %%, "
                 "rotation %.0f deg\n",
                 100 * lv.convergence_translation, 100 * lv.convergence_scale,
                 lv.convergence_rotation * 180 / kPi);
  }
}

cv::Mat ToBgr(const cv::Mat& image) {
  cv::Mat bgr;
  if (image.channels() == 1) cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  else if (image.channels() == 4) cv::cvtColor(image, bgr, cv::COLOR_BGRA2BGR);
  else bgr = image.clone();
  return bgr;
}

void DrawMesh(cv::Mat& bgr, const Shape& points, const std::vector<std::array<int, 3>>& triangles,
              const cv::Scalar& colour, int thickness) {
  drawing::DrawMeshEdges(bgr, drawing::MeshEdges(triangles), points.data(),
                         static_cast<size_t>(points.cols()), {0, 0}, colour, thickness);
}

void DrawPoints(cv::Mat& bgr, const Shape& points, const cv::Scalar& colour, int radius) {
  for (Eigen::Index i = 0; i < points.cols(); ++i)
    cv::circle(bgr, drawing::Subpixel(points(0, i), points(1, i)), radius << drawing::kSubpixelShift, colour,
               cv::FILLED, cv::LINE_AA, drawing::kSubpixelShift);
}

void DrawLabel(cv::Mat& bgr, const std::string& text, cv::Point origin, double font_scale,
               const cv::Scalar& colour) {
  cv::putText(bgr, text, origin, cv::FONT_HERSHEY_SIMPLEX, font_scale, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
  cv::putText(bgr, text, origin, cv::FONT_HERSHEY_SIMPLEX, font_scale, colour, 1, cv::LINE_AA);
}

int RunMain(const char* tool, int (*run)(int, char**), int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    return ReportError(tool, e);
  }
}

}  // namespace aam::tools
