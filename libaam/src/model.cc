#include "aam/model.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include "aam/error.h"
#include "model_data.h"

namespace aam {

const char* PredictorName(Predictor p) {
  switch (p) {
    case Predictor::kRegression: return "regression";
    case Predictor::kJacobian: return "jacobian";
  }
  return "?";
}

Model::Model(std::shared_ptr<const internal::ModelData> data) : data_(std::move(data)) {
  if (!data_) throw Error("Model: null model data");
}

namespace internal {

struct ModelAccess {
  static Model Make(std::shared_ptr<const ModelData> data) { return Model(std::move(data)); }
  static const ModelData& Data(const Model& m) { return *m.data_; }
};

Model Freeze(ModelData&& data) {
  static std::atomic<uint64_t> next_identity{1};
  data.identity = next_identity.fetch_add(1, std::memory_order_relaxed);
  return ModelAccess::Make(std::make_shared<const ModelData>(std::move(data)));
}

Model Freeze(const ModelData& data) { return Freeze(ModelData(data)); }

const ModelData& DataOf(const Model& model) { return ModelAccess::Data(model); }


}  // namespace internal

std::string ModelNameProblem(const std::string& name) {
  if (name.empty()) return "is empty";
  if (name.size() > 64) return "is " + std::to_string(name.size()) + " characters long (at most 64)";
  auto letter = [](char c) { return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z'); };
  if (!letter(name[0])) return "must start with a letter";
  for (char c : name)
    if (!(letter(c) || (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-'))
      return "may hold only letters, digits, '_', '.' and '-'";
  return "";
}

const std::string& Model::name() const { return data_->name; }
int Model::num_points() const { return data_->num_points; }
int Model::num_levels() const { return static_cast<int>(data_->levels.size()); }
int Model::channels() const { return data_->channels; }
int Model::num_params(int level) const {
  return static_cast<int>(data_->levels.at(level).combined_eigenvalues.size());
}
const std::vector<std::array<int, 3>>& Model::triangles() const { return data_->triangles; }

double Model::ParamSigma(int level, int i) const {
  return std::sqrt(std::max(0.0, data_->levels.at(level).combined_eigenvalues(i)));
}

namespace {
std::vector<double> Fractions(const Eigen::VectorXd& eig, double total) {
  std::vector<double> out;
  for (Eigen::Index i = 0; i < eig.size(); ++i) out.push_back(total > 0 ? eig(i) / total : 0);
  return out;
}
}  // namespace

ModelSummary Model::Summary() const {
  const internal::ModelData& d = *data_;
  ModelSummary s;
  s.name = d.name;
  s.num_points = d.num_points;
  s.num_triangles = static_cast<int>(d.triangles.size());
  s.num_samples = d.num_samples;
  s.channels = d.channels;
  s.mean_size = d.mean_size;
  s.shape_variance = Fractions(d.shape.eigenvalues, d.shape.total_variance);
  // The model frame has RMS radius 1 (procrustes.h).
  for (Eigen::Index i = 0; i < d.shape.eigenvalues.size(); ++i)
    s.shape_mode_px.push_back(std::sqrt(std::max(0.0, d.shape.eigenvalues(i)) / d.num_points) * d.mean_size);
  s.ws = d.ws;
  s.predictor = d.predictor;
  for (const internal::LevelModel& l : d.levels) {
    ModelSummary::Level o;
    o.texture_pixels = l.warp.num_pixels();
    o.reference_width = l.warp.width;
    o.reference_height = l.warp.height;
    o.texture_variance = Fractions(l.texture_eigenvalues, l.texture_total_variance);
    o.combined_variance = Fractions(l.combined_eigenvalues, l.combined_total_variance);
    o.fit_error_threshold = l.error_threshold;
    o.convergence_translation = l.convergence_translation;
    o.convergence_scale = l.convergence_scale;
    o.convergence_rotation = l.convergence_rotation;
    s.levels.push_back(o);
  }
  return s;
}

Shape Model::ShapeInstance(int level, const Eigen::VectorXd& c) const {
  const internal::LevelModel& l = data_->levels.at(level);
  if (c.size() != l.shape_from_params.cols() && c.size() != 0)
    throw Error("ShapeInstance: expected " + std::to_string(l.shape_from_params.cols()) +
                " parameters, got " + std::to_string(c.size()));
  Eigen::VectorXd x = data_->shape.mean;
  if (c.size()) x += l.shape_from_params * c;  // Eq. (7)
  return Eigen::Map<const Shape>(x.data(), 2, data_->num_points);
}

Shape Model::ReferenceShapeInstance(int level, const Eigen::VectorXd& c) const {
  const internal::LevelModel& l = data_->levels.at(level);
  return (l.ref_scale * ShapeInstance(level, c)).colwise() + l.ref_offset;
}

cv::Mat Model::RenderInstance(int level, const Eigen::VectorXd& c) const {
  const internal::LevelModel& l = data_->levels.at(level);
  if (c.size() != l.texture_from_params.cols() && c.size() != 0)
    throw Error("RenderInstance: wrong parameter count");
  Eigen::VectorXf g = l.texture_mean;
  if (c.size()) g += l.texture_from_params * c.cast<float>();  // Eq. (8)
  const int ch = data_->channels;
  cv::Mat out(l.warp.height, l.warp.width, ch == 3 ? CV_8UC3 : CV_8UC1, cv::Scalar::all(0));
  for (int i = 0; i < l.warp.num_pixels(); ++i) {
    uchar* px = out.ptr<uchar>(l.warp.pixel_y[i]) + l.warp.pixel_x[i] * ch;
    for (int k = 0; k < ch; ++k) {
      double v = 128.0 + 127.0 * g(i * ch + k) / 3.0;
      px[k] = static_cast<uchar>(std::clamp(v, 0.0, 255.0));
    }
  }
  return out;
}

}  // namespace aam
