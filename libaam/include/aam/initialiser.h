// Multi-scale initialisation: Algorithm 1 of the paper.
#pragma once

#include <optional>
#include <vector>

#include "aam/fitter.h"

namespace aam {

struct InitOptions {
  int transient_iterations = 3;   // m of Algorithm 1
  int final_iterations = 10;      // k of Algorithm 1 (k > m)
  int candidates = 10;            // n of Algorithm 1
  // Search ranges Psi. Scale relative to the training objects' mean size;
  // positions cover the whole image (or the prior region) with a spacing
  // set by the convergence range measured when the model was built.
  double min_scale = 0.8, max_scale = 1.25;
  double max_rotation = 0.0;      // radians either side of upright
  int param_modes = 1;            // first combined modes searched at 0, +-sigma
  // Prior: a box where the object is (e.g. from a face detector or the last
  // fit). Positions then cover the box centre +- 1/2 box size and the scale
  // is taken from the box (+- one scale step) instead of min/max_scale.
  std::optional<Box> region;
  // Bounded search for large frames: when Psi has more than
  // max_configurations entries (> 0), one Detect() call examines only part
  // `part` modulo K of K = ceil(|Psi| / max_configurations) consecutive
  // parts, so a caller covers Psi over K calls (the Tracker: one part per
  // frame while nothing is tracked) and each call costs a bounded time.
  // 0 = all of Psi. Ignored when `region` is set (a prior is searched whole).
  int max_configurations = 0;
  int part = 0;
  int max_objects = 1;            // > 1: cluster candidates by overlap
  double max_overlap = 0.3;       // IoU above which two fits are one object
  int threads = 1;
  void Validate() const;
};

// Thread safety: Detect() is const and may be called concurrently.
class Initialiser {
 public:
  Initialiser(const Model& model, const InitOptions& options = {},
              const FitOptions& fit_options = {});
  // Returns up to max_objects fits that pass the quality threshold, best
  // first; empty when no object is found. Allocates (it is not per frame).
  std::vector<FitResult> Detect(const ImagePyramid& pyramid) const;
  std::vector<FitResult> Detect(const ImagePyramid& pyramid,
                                const InitOptions& options) const;
  // Number of search configurations Theta for an image of this size (all
  // of Psi, before max_configurations splits it into parts).
  int NumConfigurations(int width, int height, const InitOptions& o) const;
  // Number of parts Detect() splits Psi into for an image of this size.
  int NumParts(int width, int height, const InitOptions& o) const;

 private:
  Fitter fitter_;
  InitOptions options_;
};

}  // namespace aam
