// An immutable, multi-resolution Active Appearance Model.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "aam/shape.h"

namespace aam {

namespace internal {
struct ModelData;
struct ModelAccess;  // libaam's own construction and access (model_data.h)
}

// How the fitter turns a texture residual into a parameter update.
enum class Predictor {
  kRegression,  // principal-component regression, Eq. (10) of the paper
  kJacobian,    // Cootes' fixed Jacobian, R = (J^T J)^-1 J^T
};

const char* PredictorName(Predictor p);

// The class name of a model built without one (BuildOptions::name), and of
// model files older than format version 3.
inline constexpr const char* kDefaultModelName = "aam";
// Why `name` cannot be a model's class name, or "" when it can: 1 to 64
// characters of [A-Za-z0-9_.-] starting with a letter (it becomes a GQuark,
// a caps-safe ROI type and a JSON string without escaping).
std::string ModelNameProblem(const std::string& name);

// What `aam-info` prints: sizes and the variance kept by each PCA.
struct ModelSummary {
  struct Level {
    int texture_pixels = 0;            // samples per channel in the reference frame
    int reference_width = 0, reference_height = 0;
    std::vector<double> texture_variance;   // fraction per kept mode
    std::vector<double> combined_variance;  // fraction per kept mode
    double fit_error_threshold = 0;         // E/m above which "absent"
    double convergence_translation = 0;     // fraction of object size
    double convergence_scale = 0;           // relative, e.g. 0.1
    double convergence_rotation = 0;        // radians
  };
  std::string name;                         // object class (Model::name)
  int num_points = 0;
  int num_triangles = 0;
  int num_samples = 0;
  int channels = 1;
  double mean_size = 0;                     // training object size, pixels
  std::vector<double> shape_variance;       // fraction per kept mode
  // Per kept mode: its standard deviation as the RMS landmark displacement
  // it causes at mean_size, in pixels (what BuildOptions::shape_mode_px
  // compares).
  std::vector<double> shape_mode_px;
  double ws = 1;                            // the Ws = r I weight of Eq. (6)
  Predictor predictor = Predictor::kRegression;
  std::vector<Level> levels;                // level 0 = full resolution
};

// The model file a user names: a path is returned as is; a short name such
// as "face" (no '/', no .aam, not an existing file) is looked up as
// face.aam in the directories of $AAM_MODEL_PATH (':'-separated), then in
// the shipped models: the source tree's models/ for a binary of the build
// tree, else the installed <datadir>/aamtrack/models. Throws aam::Error
// naming the directories searched when a short name is found nowhere.
std::string ResolveModelPath(const std::string& name_or_path);

// Thread safety: a Model never changes after construction; copies share the
// data and may be used from any number of threads. Models come from Load()
// or BuildModel() only.
class Model {
 public:
  // Loads a model file written by Save(). Throws aam::Error naming the file
  // for a missing, truncated, corrupted, wrong-version or absurd file.
  static Model Load(const std::string& path);
  // Same as Load(), but a file (the same device, inode, size and
  // modification time) that a live Model of this process was loaded from is
  // not read again: the Model returned shares that one's data, so N streams
  // tracking with one model file hold it in memory once. Thread-safe.
  static Model LoadShared(const std::string& path);
  // Writes the model atomically (temporary file + rename). Throws aam::Error.
  void Save(const std::string& path) const;

  // The object class, e.g. "face" (aam-build --name): the element uses it
  // as the roi-type of its GstVideoRegionOfInterestMeta boxes.
  const std::string& name() const;
  int num_points() const;
  int num_levels() const;
  int channels() const;  // 1 = grey, 3 = colour (BGR)
  int num_params(int level) const;   // length of the combined parameters c
  const std::vector<std::array<int, 3>>& triangles() const;
  ModelSummary Summary() const;

  // Standard deviation sqrt(lambda) of combined mode i at a level.
  double ParamSigma(int level, int i) const;
  // The shape of Eq. (7) for combined parameters c, in the model frame
  // (centred, unit size; map it with a Similarity to image pixels).
  Shape ShapeInstance(int level, const Eigen::VectorXd& c) const;
  // The model instance (Eq. (7)-(8)) rendered in its reference frame as an
  // 8-bit image; the normalised texture is mapped to mid-grey +- 3 sd.
  cv::Mat RenderInstance(int level, const Eigen::VectorXd& c) const;
  // The shape of Eq. (7) in the pixels of RenderInstance()'s image (the
  // level's reference frame), e.g. to draw the mesh over it.
  Shape ReferenceShapeInstance(int level, const Eigen::VectorXd& c) const;

 private:
  friend struct internal::ModelAccess;
  explicit Model(std::shared_ptr<const internal::ModelData> data);
  std::shared_ptr<const internal::ModelData> data_;
};

}  // namespace aam
