// Loading annotated images for BuildModel.
#include <algorithm>
#include <cctype>
#include <filesystem>
#include <system_error>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "aam/image_io.h"
#include "aam/model_builder.h"
#include "regular_file.h"

namespace aam {
namespace {

namespace fs = std::filesystem;

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool IsImageFile(const fs::path& p) {
  static const char* const kExtensions[] = {".jpg", ".jpeg", ".png", ".bmp", ".pgm", ".ppm"};
  const std::string ext = Lower(p.extension().string());
  return std::any_of(std::begin(kExtensions), std::end(kExtensions),
                     [&](const char* e) { return ext == e; });
}

// The images an input names: itself, or a directory's images sorted by name
// so that sample order (and hence the model) does not depend on readdir.
std::vector<fs::path> ExpandInput(const std::string& input) {
  std::error_code ec;
  const fs::file_status status = fs::status(input, ec);
  if (ec || !fs::exists(status)) throw Error(input + ": no such file or directory");
  if (!fs::is_directory(status)) {
    internal::CheckRegularFile(input);
    return {fs::path(input)};
  }
  std::vector<fs::path> images;
  for (fs::directory_iterator it(input, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code type_ec;
    if (it->is_regular_file(type_ec) && IsImageFile(it->path())) images.push_back(it->path());
  }
  if (ec) throw Error(input + ": cannot list directory: " + ec.message());
  if (images.empty())
    throw Error(input + ": directory holds no images (.jpg, .jpeg, .png, .bmp, .pgm, .ppm)");
  std::sort(images.begin(), images.end());
  return images;
}

// The annotation beside an image; .asf wins over .pts because it also
// carries the topology.
fs::path FindAnnotation(const fs::path& image) {
  for (const char* ext : {".asf", ".pts"}) {
    fs::path candidate = image;
    candidate.replace_extension(ext);
    std::error_code ec;
    if (fs::is_regular_file(candidate, ec)) return candidate;
  }
  fs::path stem = image;
  stem.replace_extension();
  throw Error(image.string() + ": no annotation beside it (expected " + stem.string() + ".asf or " +
              stem.string() + ".pts)");
}

// 8-bit grey stays grey, colour becomes BGR; other depths are refused
// rather than silently rescaled.
cv::Mat ReadTrainingImage(const std::string& path) {
  cv::Mat raw = ReadImage(path, cv::IMREAD_UNCHANGED);
  if (raw.depth() != CV_8U)
    throw Error(path + ": unsupported pixel depth (only 8-bit images; 16-bit and float are not supported)");
  switch (raw.channels()) {
    case 1:
    case 3:
      return raw;
    case 4: {
      cv::Mat bgr;
      cv::cvtColor(raw, bgr, cv::COLOR_BGRA2BGR);
      return bgr;
    }
    default:
      throw Error(path + ": unsupported channel count " + std::to_string(raw.channels()));
  }
}

}  // namespace

TrainingSet LoadTrainingSet(const std::vector<std::string>& inputs) {
  if (inputs.empty()) throw Error("LoadTrainingSet: no inputs");
  TrainingSet set;
  bool have_topology = false;
  std::string first_annotation;
  for (const std::string& input : inputs) {
    for (const fs::path& image_path : ExpandInput(input)) {
      TrainingSample sample;
      sample.name = image_path.string();
      sample.image = ReadTrainingImage(sample.name);
      const std::string annotation_path = FindAnnotation(image_path).string();
      Annotation a = ReadAnnotation(annotation_path, sample.image.cols, sample.image.rows);
      const Box box = BoundingBox(a.points);
      if (box.x < 0 || box.y < 0 || box.x + box.width > sample.image.cols ||
          box.y + box.height > sample.image.rows)
        throw Error(annotation_path + ": points lie outside the " + std::to_string(sample.image.cols) +
                    "x" + std::to_string(sample.image.rows) + " image " + sample.name);
      if (!set.samples.empty() && a.points.cols() != set.samples.front().points.cols())
        throw Error(annotation_path + ": " + std::to_string(a.points.cols()) + " points, but " +
                    first_annotation + " has " + std::to_string(set.samples.front().points.cols()));
      if (set.samples.empty()) first_annotation = annotation_path;
      if (!have_topology && !a.topology.empty()) {
        set.topology = a.topology;
        have_topology = true;
      }
      sample.points = std::move(a.points);
      set.samples.push_back(std::move(sample));
    }
  }
  return set;
}

}  // namespace aam
