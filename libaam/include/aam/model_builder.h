// Building an AAM from annotated images (sections 2.1-2.3 of the paper).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "aam/annotation_io.h"
#include "aam/model.h"

namespace aam {

struct TrainingSample {
  std::string name;   // image path, for messages
  cv::Mat image;      // CV_8UC1 or CV_8UC3 (BGR)
  Shape points;       // pixels
};

struct TrainingSet {
  std::vector<TrainingSample> samples;
  std::vector<LandmarkInfo> topology;  // from the first .asf, or empty
};

// Loads images and their annotations. Each input is an image or a directory
// (its .jpg/.png/.bmp/.pgm files, sorted). An image's annotation is the .asf
// or .pts beside it with the same stem. Throws aam::Error naming the file
// for an unreadable image, one above aam::kMaxImagePixels (image_io.h),
// a missing or malformed annotation, points outside
// the image or point counts that differ across the set.
TrainingSet LoadTrainingSet(const std::vector<std::string>& inputs);

enum class ModelSurface {
  kAuto,        // annotated outline when the .asf has closed outer paths, else hull
  kConvexHull,  // the paper's choice
  kAnnotated,   // closed outer paths minus holes
};

struct BuildOptions {
  // Pyramid levels; 0 = chosen from the object's size: as many as keep at
  // least 400 texture pixels and a 10-pixel RMS radius at the coarsest
  // level, at most 4 (BuildModel reports the choice: Model::num_levels()).
  int levels = 0;
  // Shape modes kept: 0 = chosen from the data, the modes whose standard
  // deviation moves the landmarks by at least shape_mode_px (RMS over the
  // landmarks, at the training images' mean object size): variation below
  // the annotation's own precision is not kept as shape. A fraction in
  // (0, 1] keeps modes up to that share of the variance instead (the paper:
  // 0.95), and shape_mode_px is not used (Validate() still checks it).
  double shape_variance = 0;
  double shape_mode_px = 0.3;
  double texture_variance = 0.95;
  double combined_variance = 0.95;
  // At most this many modes (0 = no cap), after the fractions above. Every
  // combined mode is one more parameter each fit estimates from the
  // residual: the IMM cross-validation folds (108 images) keep 42 at 0.95, and
  // Algorithm 1 then finds 91 % of the faces within 0.10 where 6 modes find
  // 94 % (4-fold cross-validation on persons 01-24, README "Fitting and
  // tracking"). The default model of 10 talking-face frames keeps 5, so the
  // cap leaves it alone; higher fractions can reach it (0.99 keeps 7 there:
  // set 0 to keep them all).
  int max_shape_modes = 0;
  int max_texture_modes = 0;
  int max_combined_modes = 6;
  bool colour = false;               // RGB texture (the paper's future work)
  // The Jacobian is the default: it generalises better beyond the training
  // images (see README, "Regression or Jacobian").
  Predictor predictor = Predictor::kJacobian;
  ModelSurface surface = ModelSurface::kAuto;
  // Reference frame size / mean object size; 0 = chosen from
  // texture_pixel_budget: the largest scale <= 1 whose level-0 frame holds
  // at most that many texture pixels (a large object is sampled more
  // sparsely; a small one at its own resolution).
  double reference_scale = 0;
  // 8000: the IMM faces' 4-fold cross-validation on the training persons
  // chose a reference scale of 0.5 for their 75-px RMS radius, 7374 pixels
  // (README, "The IMM face model"); fitting costs O(pixels).
  int texture_pixel_budget = 8000;
  int threads = 0;                   // 0 = all cores (see EffectiveThreads)
  uint32_t seed = 1;                 // perturbation experiments
  // The object class stored in the model (Model::name): 1 to 64 characters
  // of [A-Za-z0-9_.-] starting with a letter.
  std::string name = kDefaultModelName;
  // Throws aam::Error naming the first invalid field.
  void Validate() const;
};

// Reports progress: a stage name and the fraction done in [0, 1].
using BuildProgress = std::function<void(const std::string& stage, double fraction)>;

// Builds the model. Throws aam::Error for invalid options, fewer than two
// samples, degenerate shapes (coincident or collinear landmarks), a set
// with no shape variation (all shapes the same after Procrustes alignment),
// a level whose reference frame holds fewer than 100 texture pixels (too
// many levels for the object's size), or images that cannot be sampled.
Model BuildModel(const TrainingSet& training, const BuildOptions& options,
                 const BuildProgress& progress = {});

// The worker count a `threads` option stands for: itself when > 0, else the
// number of hardware threads (at least 1).
int EffectiveThreads(int requested);

}  // namespace aam
