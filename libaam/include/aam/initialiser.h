// Multi-scale initialisation: Algorithm 1 of the paper.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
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
  // Bounded search for large frames: when Psi has more than
  // max_configurations entries (> 0), one whole-frame Detect() call examines
  // only part SearchArea.part modulo K of K = ceil(|Psi| / max_configurations)
  // consecutive parts, so a caller covers Psi over K calls (the Tracker: one
  // part per frame while nothing is tracked) and each call costs a bounded
  // time. 0 = all of Psi. A search in a region is never split.
  int max_configurations = 0;
  int max_objects = 1;            // > 1: cluster candidates by overlap
  double max_overlap = 0.3;       // IoU above which two fits are one object
  int threads = 1;
  void Validate() const;
};

// Where one Detect() call looks: per call, not a setting.
struct SearchArea {
  // A box where the object is (e.g. from a face detector or the last fit).
  // Positions then cover the box centre +- 1/2 box size and the scale is
  // taken from the box (+- one scale step) instead of min/max_scale.
  // Empty: the whole frame.
  std::optional<Box> region;
  int part = 0;           // whole frame: the part of Psi (InitOptions.max_configurations)
  int max_objects = 0;    // > 0 overrides InitOptions.max_objects
  // A search that may stop early (a time budget, a cancelled background
  // search). With a deadline, the configurations are examined from index
  // `first` on (modulo |Psi|; `part` is not used) and none is started after
  // the deadline, so a caller resumes where the last call stopped
  // (SearchReport.examined); the final refinement of the candidates found
  // adds a bounded cost after it. Once *cancel is true, no configuration is
  // started and Detect() returns nothing.
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  int first = 0;
  const std::atomic<bool>* cancel = nullptr;
  // Throws aam::Error naming the first invalid field.
  void Validate() const;
};

// What one Detect() call covered.
struct SearchReport {
  int configurations = 0;  // in the searched set (the part, or all of Psi)
  int examined = 0;        // of them, those examined (fewer: stopped early)
  bool cancelled = false;
};

namespace internal {
struct WorkspacePool;
}

// Thread safety: Detect() is const and may be called concurrently.
class Initialiser {
 public:
  Initialiser(const Model& model, const InitOptions& options = {},
              const FitOptions& fit_options = {});
  // Returns up to max_objects fits that pass the quality threshold, best
  // first; empty when no object is found. Allocates (it is not per frame).
  std::vector<FitResult> Detect(const ImagePyramid& pyramid,
                                const SearchArea& area = SearchArea()) const;
  // Same, with options overriding the initialiser's.
  std::vector<FitResult> Detect(const ImagePyramid& pyramid, const InitOptions& options,
                                const SearchArea& area = SearchArea(), SearchReport* report = nullptr) const;
  // Number of search configurations Theta for an image of this size (all
  // of Psi, before max_configurations splits it into parts).
  int NumConfigurations(int width, int height, const InitOptions& o,
                        const SearchArea& area = SearchArea()) const;
  // Number of parts a whole-frame Detect() splits Psi into for this size.
  int NumParts(int width, int height, const InitOptions& o) const;
  const InitOptions& options() const { return options_; }

 private:
  Fitter fitter_;
  InitOptions options_;
  // The fitters' workspaces, kept between Detect() calls (shared by copies):
  // a search's buffers and the project-out stage's steepest-descent images
  // are made once, not on every call.
  std::shared_ptr<internal::WorkspacePool> pool_;
};

}  // namespace aam
