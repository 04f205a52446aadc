// Synthetic DAT-cassette data (section 4 of the paper).
//
// The cassette face is a procedurally drawn texture on a plane. A view is the
// homography image_from_face = shift * K * [r1 r2 t] of a pinhole camera, so
// the landmarks are exact: they are the same homography applied to the face
// points. Rendering is premultiplied-alpha compositing of the warped texture
// and its coverage mask over a background at CIF, followed by an exact 2:1
// area subsample to QCIF, a global gain/offset and additive noise.
//
// Conventions: pixel coordinates have integer values at pixel centres (the
// OpenCV convention), so the image spans [-0.5, W - 0.5]. For the 2:1
// INTER_AREA subsample QCIF pixel q averages CIF pixels 2q and 2q + 1, hence
// q = (c + 0.5) / 2 - 0.5.

#include "synthetic.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <numbers>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"

namespace aam::synth {
namespace {

// ---------------------------------------------------------------------------
// The cassette face, in millimetres: origin at the top-left corner of the
// face, x to the right, y down. Sizes follow a DAT cassette (73 x 54 mm).
constexpr double kFaceWidthMm = 73, kFaceHeightMm = 54;
constexpr double kLabelLeft = 6, kLabelRight = 67, kLabelTop = 6.5, kLabelBottom = 22.5;
constexpr double kWindowLeft = 16.5, kWindowRight = 56.5, kWindowTop = 25, kWindowBottom = 43;
constexpr double kReelY = 34, kLeftReelX = 25.5, kRightReelX = 47.5;
// The outermost band of the face has one uniform grey all round, so the
// object outline is a clean step wherever it is sampled.
constexpr double kRimMm = 2.0, kChamferMm = 3.2;

// Landmarks: outer corners (clockwise from top-left), window corners (same
// order), reel centres (left, right), top corners of the label (left, right).
constexpr std::array<std::array<double, 2>, kCassettePoints> kLandmarksMm = {{
    {0, 0}, {kFaceWidthMm, 0}, {kFaceWidthMm, kFaceHeightMm}, {0, kFaceHeightMm},
    {kWindowLeft, kWindowTop}, {kWindowRight, kWindowTop},
    {kWindowRight, kWindowBottom}, {kWindowLeft, kWindowBottom},
    {kLeftReelX, kReelY}, {kRightReelX, kReelY},
    {kLabelLeft, kLabelTop}, {kLabelRight, kLabelTop},
}};

// Texture resolutions. The face is drawn at 16 px/mm and area-reduced to
// 4 px/mm, about twice the CIF sampling of the face (~1.9 px/mm), so the
// bilinear warp never magnifies and the drawing is antialiased.
constexpr int kDrawPpm = 16;
constexpr int kTexturePpm = 4;
constexpr int kTexturePad = 2;  // zero texels around the face for the warp

// ---------------------------------------------------------------------------
// Camera. The object sits 4.5 face widths from the camera; the focal length
// makes the face 140 px wide at CIF (70 px at QCIF) when seen head on.
constexpr double kDistanceMm = 4.5 * kFaceWidthMm;
constexpr double kFocalCif = 140.0 * kDistanceMm / kFaceWidthMm;
constexpr double kCifCx = (kCifWidth - 1) / 2.0, kCifCy = (kCifHeight - 1) / 2.0;
constexpr double kQcifCx = (kQcifWidth - 1) / 2.0, kQcifCy = (kQcifHeight - 1) / 2.0;

// Test-sequence motion limits.
constexpr double kMaxRollDegrees = 15;
constexpr double kScaleAmplitude = 0.15;
constexpr double kBorderMarginPx = 4;  // QCIF; objects stay this far inside
constexpr double kAmplitudeSafetyPx = 0.5;

// Background clutter: a canvas larger than CIF, seen through a slowly
// drifting window.
constexpr int kDriftMargin = 48;
constexpr double kDriftX = 36, kDriftY = 28;

constexpr double kTrainingGrey = 128;

double Radians(double degrees) { return degrees * std::numbers::pi / 180.0; }

std::string Num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

void Validate(const CassetteOptions& o) {
  if (o.train_views < 1 || o.train_views > 1000)
    throw Error("CassetteOptions: train_views = " + std::to_string(o.train_views) +
                " must be in [1, 1000]");
  if (!(o.max_yaw_degrees >= 0 && o.max_yaw_degrees <= 60))
    throw Error("CassetteOptions: max_yaw_degrees = " + Num(o.max_yaw_degrees) +
                " must be in [0, 60]");
  if (o.frames < 1 || o.frames > 10000000)
    throw Error("CassetteOptions: frames = " + std::to_string(o.frames) +
                " must be in [1, 10000000]");
  if (!(o.noise_sd >= 0 && o.noise_sd <= 100))
    throw Error("CassetteOptions: noise_sd = " + Num(o.noise_sd) + " must be in [0, 100]");
  if (!(o.occluded_fraction >= 0.05 && o.occluded_fraction <= 0.6))
    throw Error("CassetteOptions: occluded_fraction = " + Num(o.occluded_fraction) +
                " must be in [0.05, 0.6]");
  if (o.occluder != Occluder::kNone && o.leaves_frame)
    throw Error("CassetteOptions: an occluder and leaves_frame cannot be combined");
}

void CheckIndex(const CassetteOptions& o, int index, const char* who) {
  if (index < 0 || index >= o.frames)
    throw Error(std::string(who) + ": frame index " + std::to_string(index) +
                " is outside [0, " + std::to_string(o.frames) + ")");
}

// SplitMix64: a portable stream of seed-derived numbers (std distributions
// are implementation-defined, so they are avoided for anything that must be
// reproducible across platforms).
class SeedStream {
 public:
  explicit SeedStream(uint64_t seed) : state_(seed) {}
  uint64_t Next() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }

 private:
  uint64_t state_;
};

// ---------------------------------------------------------------------------
// Drawing the face texture.

// Paints on a canvas at kDrawPpm pixels per millimetre; every coordinate is
// given in face millimetres. Filled rectangles cover exactly the pixels
// whose area lies inside, so after the area reduction edges are where the
// millimetre coordinates say.
class Painter {
 public:
  explicit Painter(cv::Mat canvas) : canvas_(std::move(canvas)) {}

  void Rect(double x0, double y0, double x1, double y1, int grey) {
    int px0 = Px(x0), py0 = Px(y0), px1 = Px(x1), py1 = Px(y1);
    cv::rectangle(canvas_, cv::Rect(px0, py0, px1 - px0, py1 - py0), cv::Scalar(grey),
                  cv::FILLED);
  }
  void Disc(double cx, double cy, double r, int grey) {
    cv::circle(canvas_, Fixed(cx, cy), FixedLen(r), cv::Scalar(grey), cv::FILLED, cv::LINE_AA,
               kShift);
  }
  void Ring(double cx, double cy, double r, double width, int grey) {
    cv::circle(canvas_, Fixed(cx, cy), FixedLen(r), cv::Scalar(grey),
               std::max(1, static_cast<int>(std::lround(width * kDrawPpm))), cv::LINE_AA,
               kShift);
  }
  void Line(double x0, double y0, double x1, double y1, double width, int grey) {
    cv::line(canvas_, Fixed(x0, y0), Fixed(x1, y1), cv::Scalar(grey),
             std::max(1, static_cast<int>(std::lround(width * kDrawPpm))), cv::LINE_AA, kShift);
  }
  void Polygon(const std::vector<std::array<double, 2>>& mm, int grey) {
    std::vector<cv::Point> pts;
    for (const auto& p : mm) pts.push_back(Fixed(p[0], p[1]));
    cv::fillConvexPoly(canvas_, pts, cv::Scalar(grey), cv::LINE_AA, kShift);
  }
  // A painter whose drawing is clipped to the given rectangle (same
  // millimetre coordinates).
  Painter Clipped(double x0, double y0, double x1, double y1, double* off_x, double* off_y) {
    int px0 = Px(x0), py0 = Px(y0);
    *off_x = static_cast<double>(px0) / kDrawPpm;
    *off_y = static_cast<double>(py0) / kDrawPpm;
    return Painter(canvas_(cv::Rect(px0, py0, Px(x1) - px0, Px(y1) - py0)));
  }

 private:
  static constexpr int kShift = 4;
  static int Px(double mm) { return static_cast<int>(std::lround(mm * kDrawPpm)); }
  // A pixel whose area is [k, k+1) has its centre at k + 0.5.
  static cv::Point Fixed(double x_mm, double y_mm) {
    return {static_cast<int>(std::lround((x_mm * kDrawPpm - 0.5) * (1 << kShift))),
            static_cast<int>(std::lround((y_mm * kDrawPpm - 0.5) * (1 << kShift)))};
  }
  static int FixedLen(double mm) {
    return static_cast<int>(std::lround(mm * kDrawPpm * (1 << kShift)));
  }
  cv::Mat canvas_;
};

// A hub seen through the window: a light flange, a dark hub, light teeth
// and a light centre, all symmetric about the reel centre landmark.
void DrawReel(Painter& p, double cx, double cy, double pack_radius, double tooth_angle) {
  p.Disc(cx, cy, pack_radius, 96);          // wound tape
  p.Ring(cx, cy, pack_radius - 1.6, 0.35, 112);
  p.Disc(cx, cy, 4.3, 205);                 // flange
  p.Disc(cx, cy, 3.4, 26);                  // hub
  for (int k = 0; k < 6; ++k) {
    double a = tooth_angle + k * std::numbers::pi / 3;
    p.Line(cx + 1.3 * std::cos(a), cy + 1.3 * std::sin(a), cx + 3.4 * std::cos(a),
           cy + 3.4 * std::sin(a), 0.7, 200);
  }
  p.Disc(cx, cy, 0.95, 215);
}

void DrawScrew(Painter& p, double cx, double cy) {
  p.Disc(cx, cy, 1.55, 32);
  p.Disc(cx, cy, 1.15, 168);
  p.Line(cx - 0.8, cy, cx + 0.8, cy, 0.35, 45);
  p.Line(cx, cy - 0.8, cx, cy + 0.8, 0.35, 45);
}

// Rows of dark "words" on the label: deterministic, fixed for all seeds.
void DrawText(Painter& p, double x0, double x1, double y0, int rows, double row_pitch,
              double height, uint64_t pattern) {
  SeedStream words(pattern);
  for (int r = 0; r < rows; ++r) {
    double y = y0 + r * row_pitch;
    double x = x0 + (r == 0 ? 0 : 1.5 * words.Uniform());
    double row_end = x1 - (r == rows - 1 ? 12 * words.Uniform() : 0);
    while (x < row_end - 1.5) {
      double len = std::min(1.8 + 5.2 * words.Uniform(), row_end - x);
      p.Rect(x, y, x + len, y + height, 34);
      x += len + 1.1 + 0.5 * words.Uniform();
    }
  }
}

cv::Mat DrawFace() {
  cv::Mat canvas(static_cast<int>(kFaceHeightMm * kDrawPpm),
                 static_cast<int>(kFaceWidthMm * kDrawPpm), CV_8UC1, cv::Scalar(0));
  Painter p(canvas);
  constexpr double W = kFaceWidthMm, H = kFaceHeightMm;

  // Body with a bevelled edge: a uniform dark rim, then a chamfer lit from
  // the top left.
  p.Rect(0, 0, W, H, 44);
  p.Rect(kChamferMm, kChamferMm, W - kChamferMm, H - kChamferMm, 74);
  p.Polygon({{kRimMm, kRimMm}, {W - kRimMm, kRimMm}, {W - kChamferMm, kChamferMm},
             {kChamferMm, kChamferMm}}, 132);
  p.Polygon({{kRimMm, kRimMm}, {kChamferMm, kChamferMm}, {kChamferMm, H - kChamferMm},
             {kRimMm, H - kRimMm}}, 112);
  p.Polygon({{W - kRimMm, kRimMm}, {W - kRimMm, H - kRimMm}, {W - kChamferMm, H - kChamferMm},
             {W - kChamferMm, kChamferMm}}, 58);
  p.Polygon({{kRimMm, H - kRimMm}, {kChamferMm, H - kChamferMm},
             {W - kChamferMm, H - kChamferMm}, {W - kRimMm, H - kRimMm}}, 52);

  // Label: a grey header band, a rule, rows of text and a logo block.
  p.Rect(kLabelLeft, kLabelTop, kLabelRight, kLabelBottom, 226);
  p.Rect(kLabelLeft, kLabelTop + 2.6, kLabelRight, kLabelTop + 3.0, 60);
  p.Rect(kLabelLeft + 2, kLabelTop + 0.6, kLabelLeft + 17, kLabelTop + 2.0, 150);
  DrawText(p, kLabelLeft + 2, 47, kLabelTop + 4.4, 3, 3.6, 1.9, 0xDA7ull);
  p.Rect(50.5, kLabelTop + 4.2, 65, kLabelBottom - 1.3, 30);       // logo block
  p.Disc(54.6, kLabelTop + 9.1, 3.1, 222);
  p.Polygon({{53.3, kLabelTop + 7.2}, {56.6, kLabelTop + 9.1}, {53.3, kLabelTop + 11.0}}, 30);
  for (int k = 0; k < 3; ++k)
    p.Rect(59.2, kLabelTop + 6.3 + 2.1 * k, 63.6, kLabelTop + 7.4 + 2.1 * k, 222);

  // Window: a light raised rim round a dark, transparent opening with the
  // two reels behind it; drawing inside is clipped to the opening.
  p.Rect(kWindowLeft - 1.2, kWindowTop - 1.2, kWindowRight + 1.2, kWindowBottom + 1.2, 158);
  p.Rect(kWindowLeft, kWindowTop, kWindowRight, kWindowBottom, 40);
  double ox = 0, oy = 0;
  Painter window = p.Clipped(kWindowLeft, kWindowTop, kWindowRight, kWindowBottom, &ox, &oy);
  window.Rect(0, kWindowBottom - kWindowTop - 2.4, kWindowRight - kWindowLeft,
              kWindowBottom - kWindowTop - 1.8, 70);  // tape path
  DrawReel(window, kLeftReelX - ox, kReelY - oy, 8.2, 0.2);
  DrawReel(window, kRightReelX - ox, kReelY - oy, 5.6, 0.65);

  // Markings beside the window, screws, and grip ribs along the bottom.
  p.Polygon({{7.2, kReelY - 2.6}, {11.6, kReelY}, {7.2, kReelY + 2.6}}, 200);
  p.Rect(60.3, kReelY - 1.9, 65.3, kReelY - 0.7, 190);
  p.Rect(60.3, kReelY + 0.7, 65.3, kReelY + 1.9, 190);
  DrawScrew(p, 5.8, 26.0);
  DrawScrew(p, W - 5.8, 26.0);
  DrawScrew(p, 5.8, H - 5.8);
  DrawScrew(p, W - 5.8, H - 5.8);
  for (double x = 12; x + 1.75 <= W - 12; x += 3.5) p.Rect(x, 46.3, x + 1.75, 50.6, 104);
  return canvas;
}

// The warp source: (grey, coverage) premultiplied, zero outside the face.
cv::Mat BuildFaceTexture() {
  cv::Mat drawn = DrawFace();
  cv::Mat reduced;
  cv::resize(drawn, reduced,
             cv::Size(static_cast<int>(kFaceWidthMm * kTexturePpm),
                      static_cast<int>(kFaceHeightMm * kTexturePpm)),
             0, 0, cv::INTER_AREA);
  cv::Mat grey;
  reduced.convertTo(grey, CV_32F);
  // A light prefilter against aliasing in the ~2:1 minifying warp. The
  // coverage is left sharp: its bilinear ramp puts the outline exactly on
  // the face border.
  cv::GaussianBlur(grey, grey, cv::Size(0, 0), 0.6, 0.6, cv::BORDER_REPLICATE);
  cv::Mat coverage(grey.size(), CV_32F, cv::Scalar(1));
  cv::copyMakeBorder(grey, grey, kTexturePad, kTexturePad, kTexturePad, kTexturePad,
                     cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::copyMakeBorder(coverage, coverage, kTexturePad, kTexturePad, kTexturePad, kTexturePad,
                     cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::Mat out;
  cv::merge(std::vector<cv::Mat>{grey, coverage}, out);
  return out;
}

const cv::Mat& FaceTexture() {
  static const cv::Mat texture = BuildFaceTexture();  // thread-safe init
  return texture;
}

// ---------------------------------------------------------------------------
// Pose and projection.

struct Pose {
  double yaw = 0;      // radians about the vertical axis; > 0 turns the right edge away
  double roll = 0;     // radians about the optical axis; > 0 is clockwise on screen
  double scale = 1;    // apparent size relative to the training views
  double shift_x = 0;  // QCIF pixels, of the face centre from the image centre
  double shift_y = 0;
};

// Maps face-centred millimetres (x right, y down, origin at the face
// centre) to CIF pixels.
cv::Matx33d CifFromFace(const Pose& pose) {
  double cy = std::cos(pose.yaw), sy = std::sin(pose.yaw);
  double cr = std::cos(pose.roll), sr = std::sin(pose.roll);
  // Columns r1 = Rz(roll) Ry(yaw) e_x, r2 = Rz(roll) e_y, t = (0, 0, Z).
  cv::Vec3d r1(cr * cy, sr * cy, sy);
  cv::Vec3d r2(-sr, cr, 0);
  cv::Vec3d t(0, 0, kDistanceMm / pose.scale);
  cv::Matx33d camera_from_face(r1[0], r2[0], t[0], r1[1], r2[1], t[1], r1[2], r2[2], t[2]);
  cv::Matx33d k(kFocalCif, 0, kCifCx + 2 * pose.shift_x, 0, kFocalCif, kCifCy + 2 * pose.shift_y,
                0, 0, 1);
  return k * camera_from_face;
}

Shape ProjectLandmarks(const Pose& pose) {
  cv::Matx33d h = CifFromFace(pose);
  Shape points(2, kCassettePoints);
  for (int i = 0; i < kCassettePoints; ++i) {
    cv::Vec3d p = h * cv::Vec3d(kLandmarksMm[i][0] - kFaceWidthMm / 2,
                                kLandmarksMm[i][1] - kFaceHeightMm / 2, 1);
    points(0, i) = (p[0] / p[2] + 0.5) / 2 - 0.5;  // CIF -> QCIF pixel centres
    points(1, i) = (p[1] / p[2] + 0.5) / 2 - 0.5;
  }
  return points;
}

// Composites the face over `background` (CIF, CV_32F) in place.
void DrawObject(const Pose& pose, cv::Mat& background) {
  // Padded texel u (pixel-centre convention) is at face millimetre
  // (u - pad + 0.5) / ppm.
  constexpr double kInvPpm = 1.0 / kTexturePpm;
  const cv::Matx33d face_from_texel(kInvPpm, 0, (0.5 - kTexturePad) * kInvPpm - kFaceWidthMm / 2,
                                    0, kInvPpm, (0.5 - kTexturePad) * kInvPpm - kFaceHeightMm / 2,
                                    0, 0, 1);
  const cv::Matx33d cif_from_face = CifFromFace(pose);

  // Warp only the object's bounding box (plus the bilinear fringe): the
  // object covers a small part of the frame.
  double lo_x = 1e9, lo_y = 1e9, hi_x = -1e9, hi_y = -1e9;
  for (int i = 0; i < 4; ++i) {
    cv::Vec3d p = cif_from_face * cv::Vec3d(kLandmarksMm[i][0] - kFaceWidthMm / 2,
                                            kLandmarksMm[i][1] - kFaceHeightMm / 2, 1);
    lo_x = std::min(lo_x, p[0] / p[2]), hi_x = std::max(hi_x, p[0] / p[2]);
    lo_y = std::min(lo_y, p[1] / p[2]), hi_y = std::max(hi_y, p[1] / p[2]);
  }
  cv::Rect box(cv::Point(static_cast<int>(std::floor(lo_x)) - 2,
                         static_cast<int>(std::floor(lo_y)) - 2),
               cv::Point(static_cast<int>(std::ceil(hi_x)) + 3,
                         static_cast<int>(std::ceil(hi_y)) + 3));
  box &= cv::Rect(0, 0, background.cols, background.rows);
  if (box.empty()) return;
  const cv::Matx33d box_from_cif(1, 0, -box.x, 0, 1, -box.y, 0, 0, 1);

  cv::Mat warped;
  cv::warpPerspective(FaceTexture(), warped, box_from_cif * cif_from_face * face_from_texel,
                      box.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0, 0));
  for (int y = 0; y < box.height; ++y) {
    const cv::Vec2f* w = warped.ptr<cv::Vec2f>(y);
    float* b = background.ptr<float>(box.y + y) + box.x;
    for (int x = 0; x < box.width; ++x) b[x] = w[x][0] + (1.0f - w[x][1]) * b[x];
  }
}

// ---------------------------------------------------------------------------
// The test sequence.

// A smooth signal in [-1, 1]: two sinusoids with periods in frames.
struct Wave {
  double period1, period2, phase1, phase2;
  double operator()(double t) const {
    constexpr double kTwoPi = 2 * std::numbers::pi;
    return 0.65 * std::sin(kTwoPi * t / period1 + phase1) +
           0.35 * std::sin(kTwoPi * t / period2 + phase2);
  }
};

struct Motion {
  Wave x, y, roll, scale, yaw, drift_x, drift_y;
  double amplitude_x = 0, amplitude_y = 0;  // QCIF pixels
};

// Largest distances of the outer corners from the image centre over every
// pose the sequence can take at its largest scale, with no translation.
std::array<double, 2> WorstHalfExtents(double max_yaw_degrees) {
  std::array<double, 2> half = {0, 0};
  constexpr int kYawSamples = 41;
  for (int iy = 0; iy < kYawSamples; ++iy) {
    double yaw = Radians(max_yaw_degrees * (2.0 * iy / (kYawSamples - 1) - 1));
    for (double roll_deg : {-kMaxRollDegrees, -kMaxRollDegrees / 2, 0.0, kMaxRollDegrees / 2,
                            kMaxRollDegrees}) {
      Pose pose{yaw, Radians(roll_deg), 1 + kScaleAmplitude, 0, 0};
      Shape p = ProjectLandmarks(pose);
      for (int i = 0; i < 4; ++i) {
        half[0] = std::max(half[0], std::abs(p(0, i) - kQcifCx));
        half[1] = std::max(half[1], std::abs(p(1, i) - kQcifCy));
      }
    }
  }
  return half;
}

Motion SequenceMotion(const CassetteOptions& o) {
  SeedStream phases(0xCA55E77Eull ^ (static_cast<uint64_t>(o.seed) << 20));
  auto wave = [&phases](double p1, double p2) {
    constexpr double kTwoPi = 2 * std::numbers::pi;
    return Wave{p1, p2, kTwoPi * phases.Uniform(), kTwoPi * phases.Uniform()};
  };
  Motion m;
  m.x = wave(173, 71);
  m.y = wave(137, 59);
  m.roll = wave(191, 83);
  m.scale = wave(229, 97);
  m.yaw = wave(157, 67);
  m.drift_x = wave(487, 211);
  m.drift_y = wave(389, 173);
  std::array<double, 2> half = WorstHalfExtents(o.max_yaw_degrees);
  m.amplitude_x =
      std::max(0.0, kQcifCx - kBorderMarginPx - half[0] - kAmplitudeSafetyPx);
  m.amplitude_y =
      std::max(0.0, kQcifCy - kBorderMarginPx - half[1] - kAmplitudeSafetyPx);
  return m;
}

// The leave-the-frame schedule: absent over [0.4, 0.55) * frames, sliding
// out to the right over the `ramp` frames before and back in from the left
// over the `ramp` frames after. Integer arithmetic keeps the interval exact.
struct Absence {
  int begin = 0, end = 0, ramp = 1;
};

Absence AbsenceOf(const CassetteOptions& o) {
  Absence a;
  if (!o.leaves_frame) return a;
  int64_t f = o.frames;
  a.begin = static_cast<int>((8 * f + 19) / 20);   // ceil(0.40 f)
  a.end = static_cast<int>((11 * f + 19) / 20);    // ceil(0.55 f)
  a.ramp = std::max<int>(1, static_cast<int>((8 * f + 50) / 100));  // round(0.08 f)
  return a;
}

bool IsAbsent(const CassetteOptions& o, int index) {
  Absence a = AbsenceOf(o);
  return index >= a.begin && index < a.end;
}

Pose SequencePose(const CassetteOptions& o, const Motion& m, int index) {
  double t = index;
  Pose pose;
  pose.yaw = Radians(o.max_yaw_degrees * m.yaw(t));
  pose.roll = Radians(kMaxRollDegrees * m.roll(t));
  pose.scale = 1 + kScaleAmplitude * m.scale(t);
  pose.shift_x = m.amplitude_x * m.x(t);
  pose.shift_y = m.amplitude_y * m.y(t);

  Absence a = AbsenceOf(o);
  if (a.end > a.begin) {
    // The slide is a pure image shift, so the distance that takes the object
    // clear of the border follows from the corners at the unshifted pose.
    // Frames next to the gap are kKeptOut of that distance out, so the
    // object is cut by the border there whatever the ramp length.
    constexpr double kKeptOut = 0.88;
    Shape corners = ProjectLandmarks(pose).leftCols(4);
    if (index >= a.begin - a.ramp && index < a.begin) {
      double u = static_cast<double>(index - (a.begin - a.ramp) + 1) / a.ramp;
      double to_clear = (kQcifWidth - 0.5) - corners.row(0).minCoeff() + 0.5;
      pose.shift_x += kKeptOut * to_clear * u * u;
    } else if (index >= a.end && index < a.end + a.ramp) {
      double u = static_cast<double>(a.end + a.ramp - index) / a.ramp;
      double to_clear = corners.row(0).maxCoeff() + 0.5 + 0.5;
      pose.shift_x -= kKeptOut * to_clear * u * u;
    }
  }
  return pose;
}

// ---------------------------------------------------------------------------
// Backgrounds.

cv::Scalar Grey(cv::RNG& rng, int lo = 15, int hi = 240) { return cv::Scalar(rng.uniform(lo, hi)); }

void DrawRandomShape(cv::Mat& img, cv::RNG& rng, int kind, cv::Mat* mask = nullptr) {
  int w = img.cols, h = img.rows;
  cv::Point c(rng.uniform(0, w), rng.uniform(0, h));
  cv::Scalar g = Grey(rng);
  auto also = [&](auto&& draw) {
    draw(img, g);
    if (mask) draw(*mask, cv::Scalar(255));
  };
  switch (kind) {
    case 0: {  // rotated rectangle
      cv::RotatedRect r(c, cv::Size2f(rng.uniform(6.f, 90.f), rng.uniform(6.f, 70.f)),
                        rng.uniform(0.f, 180.f));
      cv::Point2f v[4];
      r.points(v);
      std::vector<cv::Point> pts(v, v + 4);
      also([&](cv::Mat& m, cv::Scalar s) { cv::fillConvexPoly(m, pts, s, cv::LINE_AA); });
      break;
    }
    case 1: {  // ellipse, filled or outlined
      cv::Size axes(rng.uniform(4, 45), rng.uniform(4, 35));
      double angle = rng.uniform(0.0, 180.0);
      int thickness = rng.uniform(0, 3) == 0 ? rng.uniform(1, 5) : cv::FILLED;
      also([&](cv::Mat& m, cv::Scalar s) {
        cv::ellipse(m, c, axes, angle, 0, 360, s, thickness, cv::LINE_AA);
      });
      break;
    }
    case 2: {  // line
      cv::Point d(rng.uniform(-120, 120), rng.uniform(-120, 120));
      int thickness = rng.uniform(1, 6);
      also([&](cv::Mat& m, cv::Scalar s) { cv::line(m, c, c + d, s, thickness, cv::LINE_AA); });
      break;
    }
    default: {  // a patch of stripes
      int pw = rng.uniform(20, 70), ph = rng.uniform(15, 50), period = rng.uniform(3, 9);
      cv::Scalar g2 = Grey(rng);
      bool vertical = rng.uniform(0, 2) == 0;
      cv::Rect patch = cv::Rect(c.x, c.y, pw, ph) & cv::Rect(0, 0, w, h);
      for (int k = 0; k < (vertical ? patch.width : patch.height); k += period) {
        cv::Rect stripe = vertical ? cv::Rect(patch.x + k, patch.y, period / 2 + 1, patch.height)
                                   : cv::Rect(patch.x, patch.y + k, patch.width, period / 2 + 1);
        stripe &= patch;
        if (stripe.area() == 0) continue;
        img(stripe).setTo((k / period) % 2 ? g : g2);
        if (mask) (*mask)(stripe).setTo(255);
      }
      break;
    }
  }
}

cv::Mat BuildClutter(uint32_t seed) {
  cv::RNG rng(0x5EEDC1u + static_cast<uint64_t>(seed) * 0x2545F4914F6CDD1Dull);
  int w = kCifWidth + 2 * kDriftMargin, h = kCifHeight + 2 * kDriftMargin;

  // A linear gradient with large blurred blobs.
  cv::Mat canvas(h, w, CV_8UC1);
  double base = rng.uniform(90.0, 165.0), angle = rng.uniform(0.0, 2 * std::numbers::pi);
  double slope = rng.uniform(0.08, 0.25);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      canvas.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(
          base + slope * ((x - w / 2) * std::cos(angle) + (y - h / 2) * std::sin(angle)));
  for (int k = 0; k < 10; ++k) {
    cv::ellipse(canvas, cv::Point(rng.uniform(0, w), rng.uniform(0, h)),
                cv::Size(rng.uniform(30, 110), rng.uniform(20, 80)), rng.uniform(0.0, 180.0), 0,
                360, Grey(rng, 50, 210), cv::FILLED);
  }
  cv::GaussianBlur(canvas, canvas, cv::Size(0, 0), 9);

  // Sharp clutter.
  for (int k = 0; k < 70; ++k) DrawRandomShape(canvas, rng, k % 4 == 3 ? 3 : rng.uniform(0, 3));

  // Out-of-focus clutter: a layer and its mask blurred together.
  cv::Mat layer(h, w, CV_8UC1, cv::Scalar(0)), mask(h, w, CV_8UC1, cv::Scalar(0));
  for (int k = 0; k < 25; ++k) DrawRandomShape(layer, rng, rng.uniform(0, 3), &mask);
  cv::Mat layer_f, mask_f, canvas_f;
  layer.convertTo(layer_f, CV_32F);
  mask.convertTo(mask_f, CV_32F, 1.0 / 255);
  canvas.convertTo(canvas_f, CV_32F);
  cv::multiply(layer_f, mask_f, layer_f);  // premultiply so blurring keeps colours
  double sigma = rng.uniform(1.8, 3.5);
  cv::GaussianBlur(layer_f, layer_f, cv::Size(0, 0), sigma);
  cv::GaussianBlur(mask_f, mask_f, cv::Size(0, 0), sigma);
  cv::Mat keep = 1.0 - mask_f;
  cv::multiply(canvas_f, keep, canvas_f);
  canvas_f += layer_f;
  cv::GaussianBlur(canvas_f, canvas_f, cv::Size(0, 0), 0.5);
  return canvas_f;
}

// The clutter canvas of a seed, built once and shared read-only.
cv::Mat ClutterCanvas(uint32_t seed) {
  static std::mutex mutex;
  static std::map<uint32_t, cv::Mat> cache;
  std::lock_guard<std::mutex> lock(mutex);
  auto it = cache.find(seed);
  if (it != cache.end()) return it->second;
  if (cache.size() >= 16) cache.clear();
  return cache.emplace(seed, BuildClutter(seed)).first->second;
}

cv::Mat SequenceBackgroundCif(const CassetteOptions& o, const Motion& m, int index) {
  cv::Point2f centre(static_cast<float>(kDriftMargin + kCifCx + kDriftX * m.drift_x(index)),
                     static_cast<float>(kDriftMargin + kCifCy + kDriftY * m.drift_y(index)));
  cv::Mat out;
  cv::getRectSubPix(ClutterCanvas(o.seed), cv::Size(kCifWidth, kCifHeight), centre, out, CV_32F);
  return out;
}

cv::Mat TrainingBackgroundCif() {
  // Plain mid-grey with a faint vertical gradient.
  cv::Mat out(kCifHeight, kCifWidth, CV_32F);
  for (int y = 0; y < kCifHeight; ++y)
    out.row(y).setTo(kTrainingGrey + 8.0 * (y / (kCifHeight - 1.0) - 0.5));
  return out;
}

// CIF float -> QCIF 8-bit with lighting (gain, offset) and noise.
cv::Mat Finish(const cv::Mat& cif, double gain, double offset, double noise_sd,
               uint64_t noise_seed) {
  cv::Mat qcif;
  cv::resize(cif, qcif, cv::Size(kQcifWidth, kQcifHeight), 0, 0, cv::INTER_AREA);
  qcif.convertTo(qcif, CV_32F, gain, offset);
  if (noise_sd > 0) {
    cv::Mat noise(qcif.size(), CV_32F);
    cv::RNG rng(noise_seed);
    rng.fill(noise, cv::RNG::NORMAL, 0, noise_sd);
    qcif += noise;
  }
  cv::Mat out;
  qcif.convertTo(out, CV_8U);
  return out;
}

// ---------------------------------------------------------------------------
// Occluders and lighting effects, drawn at CIF over the composited frame.

// The object's outline (its 4 outer corners) in CIF pixels.
std::array<cv::Point2d, 4> OutlineCif(const Pose& pose) {
  const cv::Matx33d h = CifFromFace(pose);
  std::array<cv::Point2d, 4> out;
  for (int i = 0; i < 4; ++i) {
    cv::Vec3d p = h * cv::Vec3d(kLandmarksMm[i][0] - kFaceWidthMm / 2, kLandmarksMm[i][1] - kFaceHeightMm / 2, 1);
    out[i] = {p[0] / p[2], p[1] / p[2]};
  }
  return out;
}

// Sub-pixel polygon fill (4 fractional bits).
constexpr int kShift = 4;
cv::Point Fixed(cv::Point2d p) {
  return {static_cast<int>(std::lround(p.x * (1 << kShift))), static_cast<int>(std::lround(p.y * (1 << kShift)))};
}

cv::Mat OutlineMask(const std::array<cv::Point2d, 4>& outline) {
  cv::Mat mask(kCifHeight, kCifWidth, CV_8U, cv::Scalar(0));
  std::array<cv::Point, 4> pts;
  for (int i = 0; i < 4; ++i) pts[i] = Fixed(outline[i]);
  cv::fillConvexPoly(mask, pts.data(), 4, cv::Scalar(255), cv::LINE_8, kShift);
  return mask;
}

struct Bounds {
  double x0, y0, x1, y1;
  double w() const { return x1 - x0; }
  double h() const { return y1 - y0; }
};

Bounds BoundsOf(const std::array<cv::Point2d, 4>& outline) {
  Bounds b{1e9, 1e9, -1e9, -1e9};
  for (const cv::Point2d& p : outline) {
    b.x0 = std::min(b.x0, p.x), b.x1 = std::max(b.x1, p.x);
    b.y0 = std::min(b.y0, p.y), b.y1 = std::max(b.y1, p.y);
  }
  return b;
}

// The occluder's mask at size s in [0, 1] (its coverage grows with s).
cv::Mat OccluderMask(Occluder kind, const Bounds& b, double progress, double s) {
  cv::Mat mask(kCifHeight, kCifWidth, CV_8U, cv::Scalar(0));
  switch (kind) {
    case Occluder::kNone:
      break;
    case Occluder::kBlack: {  // a band from the frame's left edge
      const double x = b.x0 + s * b.w();
      cv::fillConvexPoly(mask, std::array<cv::Point, 4>{Fixed({-1, -1}), Fixed({x, -1}), Fixed({x, kCifHeight + 1.0}),
                                                        Fixed({-1, kCifHeight + 1.0})}.data(),
                         4, cv::Scalar(255), cv::LINE_8, kShift);
      break;
    }
    case Occluder::kClutter: {  // a band from the frame's top edge
      const double y = b.y0 + s * b.h();
      cv::fillConvexPoly(mask, std::array<cv::Point, 4>{Fixed({-1, -1}), Fixed({kCifWidth + 1.0, -1}),
                                                        Fixed({kCifWidth + 1.0, y}), Fixed({-1, y})}.data(),
                         4, cv::Scalar(255), cv::LINE_8, kShift);
      break;
    }
    case Occluder::kHand: {  // a palm ellipse and a forearm to the bottom edge, moving left to right
      const cv::Point2d c(b.x0 + (0.15 + 0.7 * progress) * b.w(), b.y0 + 0.72 * b.h());
      const double a = 0.9 * s * b.w(), minor = 0.62 * a;
      cv::ellipse(mask, cv::RotatedRect(cv::Point2f(c), cv::Size2f(static_cast<float>(2 * minor), static_cast<float>(2 * a)), -15.f),
                  cv::Scalar(255), cv::FILLED, cv::LINE_8);
      const double arm = 0.8 * minor, lean = 0.25;
      cv::fillConvexPoly(mask, std::array<cv::Point, 4>{Fixed({c.x - arm, c.y}), Fixed({c.x + arm, c.y}),
                                                        Fixed({c.x + arm + lean * kCifHeight, kCifHeight + 1.0}),
                                                        Fixed({c.x - arm + lean * kCifHeight, kCifHeight + 1.0})}.data(),
                         4, cv::Scalar(255), cv::LINE_8, kShift);
      break;
    }
  }
  return mask;
}

double Coverage(const cv::Mat& object, const cv::Mat& occluder, double object_area) {
  cv::Mat both;
  cv::bitwise_and(object, occluder, both);
  return cv::countNonZero(both) / object_area;
}

// Draws the occluder over `cif` covering `fraction` of the object; returns
// its mask (CIF) and the coverage reached.
cv::Mat DrawOccluder(const CassetteOptions& o, const Pose& pose, double progress, cv::Mat& cif, double* coverage) {
  const std::array<cv::Point2d, 4> outline = OutlineCif(pose);
  const cv::Mat object = OutlineMask(outline);
  const double area = std::max(1, cv::countNonZero(object));
  const Bounds b = BoundsOf(outline);
  double lo = 0, hi = 1.5;
  for (int it = 0; it < 30; ++it) {
    const double mid = 0.5 * (lo + hi);
    (Coverage(object, OccluderMask(o.occluder, b, progress, mid), area) < o.occluded_fraction ? lo : hi) = mid;
  }
  cv::Mat mask = OccluderMask(o.occluder, b, progress, hi);
  *coverage = Coverage(object, mask, area);
  cv::Mat layer(cif.size(), CV_32F);
  switch (o.occluder) {
    case Occluder::kNone:
      return mask;
    case Occluder::kBlack:
      layer.setTo(10.0);
      break;
    case Occluder::kClutter: {
      cv::Mat canvas = ClutterCanvas(o.seed ^ 0x0CC1u);
      canvas(cv::Rect(kDriftMargin / 2, kDriftMargin / 2, kCifWidth, kCifHeight)).copyTo(layer);
      break;
    }
    case Occluder::kHand: {  // skin grey with a shading gradient and knuckle creases
      const double cx = b.x0 + (0.15 + 0.7 * progress) * b.w();
      for (int y = 0; y < layer.rows; ++y)
        for (int x = 0; x < layer.cols; ++x) {
          const double crease = 0.5 + 0.5 * std::cos((x - cx) * 0.35 + y * 0.08);
          layer.at<float>(y, x) = static_cast<float>(150 + 0.25 * (x - cx) - 22 * crease * crease * crease * crease);
        }
      break;
    }
  }
  layer.copyTo(cif, mask);
  return mask;
}

// A shadow edge (gain 0.45 behind it, a 6 CIF px soft edge) sweeping
// across the object, or a saturating highlight moving over it.
void DrawLighting(Lighting kind, const Pose& pose, double progress, cv::Mat& cif) {
  const Bounds b = BoundsOf(OutlineCif(pose));
  if (kind == Lighting::kShadowEdge) {
    const double angle = Radians(20), nx = std::cos(angle), ny = std::sin(angle);
    const cv::Point2d at(b.x0 + (0.1 + 0.8 * progress) * b.w(), 0.5 * (b.y0 + b.y1));
    for (int y = 0; y < cif.rows; ++y) {
      float* row = cif.ptr<float>(y);
      for (int x = 0; x < cif.cols; ++x) {
        const double d = (x - at.x) * nx + (y - at.y) * ny;  // < 0: in the shadow
        const double t = std::clamp(0.5 + d / 6.0, 0.0, 1.0);
        row[x] *= static_cast<float>(0.45 + 0.55 * t * t * (3 - 2 * t));
      }
    }
  } else if (kind == Lighting::kHighlight) {
    const cv::Point2d c(b.x0 + (0.2 + 0.6 * progress) * b.w(), b.y0 + (0.25 + 0.5 * progress) * b.h());
    const double sigma = 0.11 * b.w();
    for (int y = 0; y < cif.rows; ++y) {
      float* row = cif.ptr<float>(y);
      for (int x = 0; x < cif.cols; ++x) {
        const double d2 = (x - c.x) * (x - c.x) + (y - c.y) * (y - c.y);
        row[x] += static_cast<float>(300 * std::exp(-d2 / (2 * sigma * sigma)));
      }
    }
  }
}

// One frame of the sequence, with or without the object.
SyntheticImage RenderSequence(const CassetteOptions& o, int index, bool with_object) {
  const Motion motion = SequenceMotion(o);
  cv::Mat cif = SequenceBackgroundCif(o, motion, index);
  SyntheticImage result;
  if (with_object && !IsAbsent(o, index)) {
    Pose pose = SequencePose(o, motion, index);
    DrawObject(pose, cif);
    result.points = ProjectLandmarks(pose);
    result.occluded.assign(kCassettePoints, 0);
    const FrameRange window = DisturbanceWindow(o);
    if (window.contains(index)) {
      const double progress = static_cast<double>(index - window.begin) / std::max(1, window.end - window.begin - 1);
      if (o.occluder != Occluder::kNone) {
        const cv::Mat mask = DrawOccluder(o, pose, progress, cif, &result.occluded_area);
        for (int i = 0; i < kCassettePoints; ++i) {
          // QCIF q -> CIF c = 2 q + 0.5.
          const int x = static_cast<int>(std::lround(2 * result.points(0, i) + 0.5));
          const int y = static_cast<int>(std::lround(2 * result.points(1, i) + 0.5));
          result.occluded[static_cast<size_t>(i)] =
              x >= 0 && y >= 0 && x < mask.cols && y < mask.rows && mask.at<uint8_t>(y, x) != 0;
        }
      }
      DrawLighting(o.lighting, pose, progress, cif);
    }
  } else {
    result.points.resize(2, 0);
  }
  // Lighting ramps smoothly from dim to bright over the sequence.
  double t = o.frames > 1 ? static_cast<double>(index) / (o.frames - 1) : 0;
  double s = t * t * (3 - 2 * t);
  double gain = 0.75 + 0.40 * s, offset = -15 + 30 * s;
  uint64_t noise_seed = static_cast<uint64_t>(o.seed) * 7919u + static_cast<uint64_t>(index);
  result.image = Finish(cif, gain, offset, o.noise_sd, noise_seed);
  return result;
}

// ---------------------------------------------------------------------------
// Files.

namespace fs = std::filesystem;

void CreateDirectory(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    throw Error("WriteCassetteDataset: cannot create directory '" + dir.string() +
                "': " + (ec ? ec.message() : "not a directory"));
}

void WritePng(const fs::path& path, const cv::Mat& image) {
  bool ok = false;
  try {
    ok = cv::imwrite(path.string(), image);
  } catch (const cv::Exception& e) {
    throw Error("WriteCassetteDataset: cannot write '" + path.string() + "': " + e.what());
  }
  if (!ok) throw Error("WriteCassetteDataset: cannot write '" + path.string() + "'");
}

std::string Numbered(const char* format, int n) {
  char name[64];
  std::snprintf(name, sizeof(name), format, n);
  return name;
}

}  // namespace

const char* OccluderName(Occluder o) {
  switch (o) {
    case Occluder::kNone: return "none";
    case Occluder::kBlack: return "black";
    case Occluder::kClutter: return "clutter";
    case Occluder::kHand: return "hand";
  }
  return "?";
}

const char* LightingName(Lighting l) {
  switch (l) {
    case Lighting::kNone: return "none";
    case Lighting::kShadowEdge: return "shadow";
    case Lighting::kHighlight: return "highlight";
  }
  return "?";
}

FrameRange DisturbanceWindow(const CassetteOptions& o) {
  FrameRange r;
  if (o.occluder == Occluder::kNone && o.lighting == Lighting::kNone) return r;
  const int64_t f = o.frames;
  r.begin = static_cast<int>((7 * f + 19) / 20);   // ceil(0.35 f)
  r.end = static_cast<int>((13 * f + 19) / 20);    // ceil(0.65 f)
  return r;
}

std::vector<LandmarkInfo> CassetteTopology() {
  std::vector<LandmarkInfo> t(kCassettePoints);
  // Path 0: the outline, closed.
  for (int i = 0; i < 4; ++i) t[i] = {0, 0, (i + 3) % 4, (i + 1) % 4};
  // Path 1: the window, closed, inside the outline.
  for (int i = 0; i < 4; ++i) t[4 + i] = {1, kPointInner, 4 + (i + 3) % 4, 4 + (i + 1) % 4};
  // Paths 2 and 3: reel centres and label corners, open (AAM-API marks the
  // ends of an open path by connecting them to themselves).
  t[8] = {2, kPointInner | kPointOpenPath, 8, 9};
  t[9] = {2, kPointInner | kPointOpenPath, 8, 9};
  t[10] = {3, kPointInner | kPointOpenPath, 10, 11};
  t[11] = {3, kPointInner | kPointOpenPath, 10, 11};
  return t;
}

TrainingSet CassetteTrainingSet(const CassetteOptions& options) {
  TrainingSet ts;
  const std::vector<SyntheticImage> views = RenderCassetteTrainingSet(options);
  for (size_t i = 0; i < views.size(); ++i)
    ts.samples.push_back({"cassette_" + std::to_string(i), views[i].image, views[i].points});
  ts.topology = CassetteTopology();
  return ts;
}

std::vector<SyntheticImage> RenderCassetteTrainingSet(const CassetteOptions& options) {
  Validate(options);
  std::vector<SyntheticImage> views;
  views.reserve(options.train_views);
  for (int i = 0; i < options.train_views; ++i) {
    double f = options.train_views > 1 ? 2.0 * i / (options.train_views - 1) - 1 : 0;
    Pose pose;
    pose.yaw = Radians(options.max_yaw_degrees * f);
    cv::Mat cif = TrainingBackgroundCif();
    DrawObject(pose, cif);
    views.push_back({Finish(cif, 1, 0, 0, 0), ProjectLandmarks(pose)});
  }
  return views;
}

// Points keep >= 4 px from the border, except with leaves_frame: while the
// object slides out and back in, some (never all) points lie outside the
// image; over [0.4, 0.55) * frames the points are empty.
SyntheticImage RenderCassetteFrame(const CassetteOptions& options, int index) {
  Validate(options);
  CheckIndex(options, index, "RenderCassetteFrame");
  return RenderSequence(options, index, true);
}

cv::Mat RenderBackground(const CassetteOptions& options, int index) {
  Validate(options);
  CheckIndex(options, index, "RenderBackground");
  return RenderSequence(options, index, false).image;
}

void WriteCassetteDataset(const std::string& dir, const CassetteOptions& options) {
  Validate(options);
  const fs::path train_dir = fs::path(dir) / "train";
  const fs::path sequence_dir = fs::path(dir) / "sequence";
  CreateDirectory(train_dir);
  CreateDirectory(sequence_dir);

  std::vector<SyntheticImage> views = RenderCassetteTrainingSet(options);
  for (int i = 0; i < static_cast<int>(views.size()); ++i) {
    std::string stem = Numbered("cassette_%02d", i);
    WritePng(train_dir / (stem + ".png"), views[i].image);
    Annotation annotation{views[i].points, CassetteTopology(), stem + ".png"};
    WriteAsf((train_dir / (stem + ".asf")).string(), annotation, kQcifWidth, kQcifHeight);
  }

  const fs::path csv_path = sequence_dir / "groundtruth.csv";
  std::ofstream csv(csv_path);
  if (!csv) throw Error("WriteCassetteDataset: cannot open '" + csv_path.string() + "'");
  csv << "frame,present";
  for (int i = 0; i < kCassettePoints; ++i) csv << ",x" << i << ",y" << i;
  csv << '\n';
  for (int f = 0; f < options.frames; ++f) {
    SyntheticImage frame = RenderSequence(options, f, true);
    std::string stem = Numbered("frame_%05d", f);
    WritePng(sequence_dir / (stem + ".png"), frame.image);
    bool present = frame.points.cols() == kCassettePoints;
    if (present) WritePts((sequence_dir / (stem + ".pts")).string(), frame.points);
    csv << f << ',' << (present ? 1 : 0);
    for (int i = 0; i < kCassettePoints; ++i) {
      if (present) {
        char xy[64];
        std::snprintf(xy, sizeof(xy), ",%.6f,%.6f", frame.points(0, i), frame.points(1, i));
        csv << xy;
      } else {
        csv << ",,";
      }
    }
    csv << '\n';
  }
  csv.close();
  if (!csv) throw Error("WriteCassetteDataset: cannot write '" + csv_path.string() + "'");
  if (options.occluder == Occluder::kNone) return;

  const fs::path occ_path = sequence_dir / "occlusion.csv";
  std::ofstream occ(occ_path);
  if (!occ) throw Error("WriteCassetteDataset: cannot open '" + occ_path.string() + "'");
  occ << "frame,area";
  for (int i = 0; i < kCassettePoints; ++i) occ << ",o" << i;
  occ << '\n';
  const FrameRange window = DisturbanceWindow(options);
  for (int f = window.begin; f < window.end; ++f) {
    SyntheticImage frame = RenderSequence(options, f, true);
    char area[32];
    std::snprintf(area, sizeof(area), "%.4f", frame.occluded_area);
    occ << f << ',' << area;
    for (uint8_t hidden : frame.occluded) occ << ',' << static_cast<int>(hidden);
    occ << '\n';
  }
  occ.close();
  if (!occ) throw Error("WriteCassetteDataset: cannot write '" + occ_path.string() + "'");
}

}  // namespace aam::synth
