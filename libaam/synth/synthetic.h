// Synthetic data that reproduces the paper's experiment (section 4): a
// planar, textured "DAT cassette" seen in perspective, with exact landmarks.
// Deterministic from a seed. Used by aam-synth, the demo and the tests.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "aam/annotation_io.h"
#include "aam/model_builder.h"
#include "aam/shape.h"

namespace aam::synth {

constexpr int kQcifWidth = 176, kQcifHeight = 144;
constexpr int kCifWidth = 352, kCifHeight = 288;
constexpr int kCassettePoints = 12;

// What hides or relights part of the object in the test sequence, over its
// disturbance window: frames [ceil(0.35 f), ceil(0.65 f)) of f frames.
enum class Occluder {
  kNone,
  kBlack,    // a black band over the object's left side
  kClutter,  // a band of textured clutter over its top (the label)
  kHand,     // a moving hand-like blob (palm and forearm) over its lower half
};
enum class Lighting {
  kNone,
  kShadowEdge,  // a soft shadow edge sweeping across the object (gain 0.45)
  kHighlight,   // a saturating specular highlight moving over the object
};
const char* OccluderName(Occluder o);
const char* LightingName(Lighting l);

struct CassetteOptions {
  uint32_t seed = 1;
  int train_views = 5;            // views rotated about the vertical axis
  double max_yaw_degrees = 30;    // training views span [-max, +max]
  int frames = 300;               // length of the test sequence
  double noise_sd = 4.0;          // grey levels, test sequence only
  // When true the object leaves the frame (frames [0.4, 0.55) of the
  // sequence have no object) and comes back.
  bool leaves_frame = false;
  // Occlusion: each frame of the window, the occluder covers exactly
  // occluded_fraction (within 1 %) of the object's outline area.
  Occluder occluder = Occluder::kNone;
  double occluded_fraction = 0.3;  // in [0.05, 0.6]
  Lighting lighting = Lighting::kNone;
};

// The disturbance window [begin, end) of a sequence (empty without one).
struct FrameRange {
  int begin = 0, end = 0;
  bool contains(int i) const { return i >= begin && i < end; }
};
FrameRange DisturbanceWindow(const CassetteOptions& options);

struct SyntheticImage {
  cv::Mat image;   // CV_8UC1, QCIF
  Shape points;    // 12 landmarks in pixels; empty when the object is absent
  // Per landmark, 1 when the occluder hides it (same length as points).
  std::vector<uint8_t> occluded;
  double occluded_area = 0;  // fraction of the object's outline area hidden
};

// The landmark topology written to the .asf files (one closed outer path of
// the 4 corners + inner points).
std::vector<LandmarkInfo> CassetteTopology();

// The training set: `train_views` views, rendered at CIF, subsampled to
// QCIF greyscale on a plain background.
std::vector<SyntheticImage> RenderCassetteTrainingSet(const CassetteOptions& options);
// The same views as a TrainingSet (samples "cassette_<i>", the cassette's
// topology): what BuildModel takes.
TrainingSet CassetteTrainingSet(const CassetteOptions& options);

// Frame `index` (0-based, < frames) of the test sequence: the object moves
// (translation, in-plane rotation, scale, out-of-plane rotation within the
// training range) over a cluttered background, with noise and a lighting
// change. Deterministic: the same options and index give the same frame.
SyntheticImage RenderCassetteFrame(const CassetteOptions& options, int index);

// A cluttered frame of the same kind without the object.
cv::Mat RenderBackground(const CassetteOptions& options, int index);

// Writes the data set into `dir`: train/cassette_NN.png + .asf,
// sequence/frame_NNNNN.png + .pts, sequence/groundtruth.csv
// (frame,present,x0,y0,...,x11,y11) and, with an occluder,
// sequence/occlusion.csv (frame,area,o0,...,o11: the hidden fraction of the
// object and 1 per hidden landmark). Creates directories; throws aam::Error.
void WriteCassetteDataset(const std::string& dir, const CassetteOptions& options);

}  // namespace aam::synth
