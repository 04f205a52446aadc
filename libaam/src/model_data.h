// The contents of a built model (internal; aam::Model is its public face).
// Every field here is written by model_io.cc; a field added here must be
// added there too (and the format version bumped).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "aam/annotation_io.h"
#include "aam/model.h"

namespace aam::internal {

// How far a stored barycentric weight may lie outside [0, 1], and its
// three weights' sum from 1: BuildWarpTable's weights are doubles within
// 1e-9 of the triangle rounded to float (error <= 6e-8 each, <= 1.8e-7 in
// the sum). SampleTexture's fast path relies on this bound (see there).
inline constexpr double kBarycentricTolerance = 1e-6;

// Piecewise-affine warp over the Delaunay triangulation of the mean shape,
// as a table: per sample pixel of the reference frame its triangle and its
// barycentric coordinates. Pixels are sorted by triangle, so the warp of a
// shape is, per triangle, three vertex lookups and then a walk.
// Invariants (Model::Load checks them): pixels inside the width x height
// frame; barycentric weights in [0, 1] and summing to 1 per sample, within
// kBarycentricTolerance; triangle_begin runs from 0 to num_pixels(),
// never decreasing, one entry per triangle plus one.
struct WarpTable {
  int width = 0, height = 0;         // reference image size (pixels)
  Eigen::Matrix2Xd vertices;         // the mean shape in reference pixels
  std::vector<int32_t> pixel_x, pixel_y;    // per sample
  std::vector<float> barycentric;           // 3 per sample: weights of v0, v1, v2
  // The weights of v1 and v2 again, one array each (SampleTexture's
  // vectorised loop reads them so); made from `barycentric` by
  // FinishWarpTable(), not stored in model files.
  std::vector<float> beta, gamma;
  std::vector<int32_t> triangle_begin;      // per triangle + 1: sample range
  int num_pixels() const { return static_cast<int>(pixel_x.size()); }
};

// Eq. (2): x = mean + Phi_s b_s, in the model frame (Procrustes-aligned,
// centroid at 0, RMS radius of the mean = 1). Shared by all levels.
struct ShapeModel {
  Eigen::VectorXd mean;          // 2n, interleaved x0 y0 x1 y1 ...
  Eigen::MatrixXd modes;         // Phi_s, 2n x t_s (orthonormal columns)
  Eigen::VectorXd eigenvalues;   // lambda_s, t_s
  double total_variance = 0;     // sum of all eigenvalues before truncation
};

struct LevelModel {
  // Reference frame of this level: ref_pixel = ref_scale * model + ref_offset.
  double ref_scale = 1;
  Eigen::Vector2d ref_offset = Eigen::Vector2d::Zero();
  WarpTable warp;

  // Eq. (4): g = mean + Phi_g b_g; textures normalised to zero mean and unit
  // variance; length m * channels (channel-interleaved per pixel).
  Eigen::VectorXf texture_mean;
  Eigen::MatrixXf texture_modes;         // Phi_g, (m ch) x t_g
  Eigen::VectorXd texture_eigenvalues;   // t_g
  double texture_total_variance = 0;

  // Eq. (5)-(6): b = [Ws b_s; b_g] = Q c.
  Eigen::MatrixXd combined_modes;        // Q, (t_s + t_g) x p
  Eigen::VectorXd combined_eigenvalues;  // p
  double combined_total_variance = 0;

  // Eq. (7)-(8), precomputed: x = mean_s + S c, g = mean_g + T c.
  Eigen::MatrixXd shape_from_params;     // Phi_s Ws^-1 Q_s, 2n x p
  Eigen::MatrixXf texture_from_params;   // Phi_g Q_g, (m ch) x p

  // Eq. (10): dp = R dg with dp = [pose (4); dc (p)]; pose increments are
  // (a - 1, b, tx, ty) of a similarity in the model frame.
  Eigen::MatrixXf predictor;             // R, (4 + p) x (m ch)

  // Learnt at build time.
  double error_threshold = 0;            // E / (m ch) above which "absent"
  double convergence_translation = 0.1;  // model units (RMS radius = 1)
  double convergence_scale = 0.1;
  double convergence_rotation = 0.1;     // radians
};

struct ModelData {
  int num_points = 0;
  int channels = 1;
  int num_samples = 0;
  std::vector<LandmarkInfo> topology;
  std::vector<std::array<int, 3>> triangles;
  ShapeModel shape;
  double ws = 1;            // Ws = ws * I, Eq. (6)
  double mean_size = 0;     // mean RMS radius of the training shapes, pixels
  Predictor predictor = Predictor::kRegression;
  // The object class (BuildOptions::name): the ROI type of the element's
  // boxes. Version 2 files have none and read as kDefaultModelName.
  std::string name = kDefaultModelName;
  std::vector<LevelModel> levels;
  // Process-unique identity, set by Freeze() and never saved: caches keyed
  // by it (FitWorkspace) cannot mistake a new model for a freed one that
  // happened to live at the same address.
  uint64_t identity = 0;
};

// The one way libaam turns finished data into a Model: it takes the data,
// stamps a fresh identity and from then on the data never changes.
Model Freeze(ModelData&& data);
// Freezes a copy (for drafts, tests and fuzzers that build data by hand).
Model Freeze(const ModelData& data);
// The data behind a model, for libaam's own algorithms.
const ModelData& DataOf(const Model& model);

// The model file's checksum (FNV-1a 64) over `size` bytes: the trailer
// holds it for every byte before it (model_io.cc).
uint64_t ModelFileChecksum(const unsigned char* data, size_t size);

}  // namespace aam::internal
