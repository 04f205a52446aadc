// dlib as a peer on the FGNet talking face (issue 13): dlib 19.24's HOG
// frontal face detector and its 68-point shape predictor (iBUG markup,
// Debian's libdlib-data) against our person-specific model built from
// frames 0, 10, ..., 90 with the default build options, tracking frames
// 100-199 from automatic initialisation with the tracker's defaults.
//
// The two markups differ (FGNet's XM2VTS-style 68 points against iBUG's),
// so the points they share are fixed on frames 0-99: for each truth point
// the dlib point nearest to it on average, kept where the pairing is
// mutual, with the pair's mean offset there. Frames 100-199 are scored on those
// truth points for both methods: per frame the mean point error, then the
// mean, 95th percentile and worst over frames; plus per-frame CPU (process
// time, one thread) of dlib's detection, its prediction and our tracking.
//
//   bench_dlib [DATA_DIR]   (default ../shared/data; exits 77 without it)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <string>
#include <vector>

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <dlib/opencv/cv_image.h>
#include <opencv2/imgcodecs.hpp>

#include "aam/annotation_io.h"
#include "aam/model_builder.h"
#include "aam/tracker.h"

namespace {

namespace fs = std::filesystem;

double CpuMs() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

std::string Name(const fs::path& dir, const char* sub, int i, const char* ext) {
  char name[64];
  std::snprintf(name, sizeof name, "franck_%05d.%s", i, ext);
  return (dir / sub / name).string();
}

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? NAN : s / static_cast<double>(v.size());
}

struct DlibFit {
  bool found = false;
  aam::Shape points;  // 2 x 68, iBUG order
  double detect_ms = 0, predict_ms = 0;
};

DlibFit RunDlib(dlib::frontal_face_detector& detector, const dlib::shape_predictor& predictor, const cv::Mat& grey) {
  DlibFit f;
  const dlib::cv_image<unsigned char> img(grey);
  const double t0 = CpuMs();
  const std::vector<dlib::rectangle> faces = detector(img);
  const double t1 = CpuMs();
  f.detect_ms = t1 - t0;
  if (faces.empty()) return f;
  // The largest face.
  const dlib::rectangle box = *std::max_element(
      faces.begin(), faces.end(), [](const dlib::rectangle& a, const dlib::rectangle& b) { return a.area() < b.area(); });
  const dlib::full_object_detection shape = predictor(img, box);
  f.predict_ms = CpuMs() - t1;
  f.found = shape.num_parts() == 68;
  f.points.resize(2, static_cast<Eigen::Index>(shape.num_parts()));
  for (unsigned long i = 0; i < shape.num_parts(); ++i) {
    f.points(0, static_cast<Eigen::Index>(i)) = static_cast<double>(shape.part(i).x());
    f.points(1, static_cast<Eigen::Index>(i)) = static_cast<double>(shape.part(i).y());
  }
  return f;
}

}  // namespace

int main(int argc, char** argv) {
  const fs::path data = argc > 1 ? fs::path(argv[1]) : fs::path("../shared/data");
  const fs::path dir = data / "talking_face";
  const std::string model_file = "/usr/share/dlib/shape_predictor_68_face_landmarks.dat";
  if (!fs::is_directory(dir / "images")) {
    std::fprintf(stderr, "bench_dlib: %s is absent; skipped\n", dir.c_str());
    return 77;
  }
  if (!fs::exists(model_file)) {
    std::fprintf(stderr, "bench_dlib: %s is absent (Debian package libdlib-data); skipped\n", model_file.c_str());
    return 77;
  }
  dlib::frontal_face_detector detector = dlib::get_frontal_face_detector();
  dlib::shape_predictor predictor;
  dlib::deserialize(model_file) >> predictor;

  std::vector<cv::Mat> grey(200);
  std::vector<aam::Shape> truth(200);
  for (int i = 0; i < 200; ++i) {
    grey[static_cast<size_t>(i)] = cv::imread(Name(dir, "images", i, "jpg"), cv::IMREAD_GRAYSCALE);
    if (grey[static_cast<size_t>(i)].empty()) {
      std::fprintf(stderr, "bench_dlib: cannot read %s\n", Name(dir, "images", i, "jpg").c_str());
      return 1;
    }
    truth[static_cast<size_t>(i)] = aam::ReadPts(Name(dir, "points", i, "pts")).points;
  }

  // dlib on every frame.
  std::vector<DlibFit> fits(200);
  for (int i = 0; i < 200; ++i) fits[static_cast<size_t>(i)] = RunDlib(detector, predictor, grey[static_cast<size_t>(i)]);

  // The shared points, from frames 0-99.
  const Eigen::Index nt = truth[0].cols(), nd = 68;
  Eigen::MatrixXd dist = Eigen::MatrixXd::Zero(nt, nd);
  int used = 0;
  for (int i = 0; i < 100; ++i) {
    if (!fits[static_cast<size_t>(i)].found) continue;
    ++used;
    for (Eigen::Index a = 0; a < nt; ++a)
      for (Eigen::Index b = 0; b < nd; ++b)
        dist(a, b) += (truth[static_cast<size_t>(i)].col(a) - fits[static_cast<size_t>(i)].points.col(b)).norm();
  }
  if (used == 0) {
    std::fprintf(stderr, "bench_dlib: dlib found no face on frames 0-99\n");
    return 1;
  }
  dist /= used;
  std::vector<std::pair<int, int>> shared;  // (truth point, dlib point)
  for (Eigen::Index a = 0; a < nt; ++a) {
    Eigen::Index b = 0, back = 0;
    dist.row(a).minCoeff(&b);
    dist.col(b).minCoeff(&back);
    if (back == a) shared.push_back({static_cast<int>(a), static_cast<int>(b)});
  }
  // Each pair's mean offset on frames 0-99 (truth minus dlib, pixels: the
  // face keeps its size in this video) is part of the correspondence: it
  // takes out where the two markups put "the same" point differently.
  std::vector<Eigen::Vector2d> offset(shared.size(), Eigen::Vector2d::Zero());
  for (int i = 0; i < 100; ++i) {
    if (!fits[static_cast<size_t>(i)].found) continue;
    for (size_t k = 0; k < shared.size(); ++k)
      offset[k] += (truth[static_cast<size_t>(i)].col(shared[k].first) - fits[static_cast<size_t>(i)].points.col(shared[k].second)) / used;
  }
  double mean_offset = 0;
  for (const Eigen::Vector2d& o : offset) mean_offset += o.norm() / static_cast<double>(offset.size());
  std::printf("bench_dlib: %zu shared points (mutual nearest on frames 0-99, where dlib found a face on %d), mean "
              "markup offset %.2f px\n",
              shared.size(), used, mean_offset);


  // Ours: the person-specific model of frames 0, 10, ..., 90, default options.
  aam::TrainingSet ts;
  for (int i = 0; i <= 90; i += 10)
    ts.samples.push_back({Name(dir, "images", i, "jpg"), grey[static_cast<size_t>(i)], truth[static_cast<size_t>(i)]});
  aam::BuildOptions bo;
  bo.threads = 1;
  const aam::Model model = aam::BuildModel(ts, bo);
  aam::TrackerOptions to;
  to.init.threads = 1;
  aam::Tracker tracker(model, to);

  // dlib's points with the pairs' offsets (`corrected`) or as they are.
  auto shared_error = [&](const aam::Shape& pts, bool dlib_order, bool corrected, int frame) {
    double s = 0;
    for (size_t k = 0; k < shared.size(); ++k) {
      const auto [a, b] = shared[k];
      Eigen::Vector2d p = pts.col(dlib_order ? b : a);
      if (corrected) p += offset[k];
      s += (p - truth[static_cast<size_t>(frame)].col(a)).norm();
    }
    return s / static_cast<double>(shared.size());
  };
  std::vector<double> ours, theirs, theirs_raw, ours_all, track_ms, detect_ms, predict_ms;
  int ours_lost = 0, theirs_missed = 0;
  for (int i = 100; i < 200; ++i) {
    const double t0 = CpuMs();
    const std::vector<aam::TrackedObject>& objects = tracker.Process(grey[static_cast<size_t>(i)]);
    const double ms = CpuMs() - t0;
    if (i > 100) track_ms.push_back(ms);  // frame 100 runs Algorithm 1
    if (objects.empty() || objects[0].state == aam::TrackState::kLost) {
      ++ours_lost;
    } else {
      ours.push_back(shared_error(objects[0].fit.shape_in_image, false, false, i));
      ours_all.push_back((objects[0].fit.shape_in_image - truth[static_cast<size_t>(i)]).colwise().norm().mean());
    }
    const DlibFit& f = fits[static_cast<size_t>(i)];
    detect_ms.push_back(f.detect_ms);
    if (!f.found) {
      ++theirs_missed;
      continue;
    }
    predict_ms.push_back(f.predict_ms);
    theirs.push_back(shared_error(f.points, true, true, i));
    theirs_raw.push_back(shared_error(f.points, true, false, i));
  }
  std::printf("\nframes 100-199, error on the %zu shared points (per-frame mean, px):\n", shared.size());
  std::printf("| method | frames | mean | 95th pct | worst | CPU per frame (median) |\n|---|---|---|---|---|---|\n");
  std::printf("| ours (model of frames 0, 10, ..., 90, default build, tracker defaults) | %zu | %.2f | %.2f | %.2f | "
              "%.3f ms tracking |\n",
              ours.size(), Mean(ours), Percentile(ours, 0.95), ours.empty() ? NAN : *std::max_element(ours.begin(), ours.end()),
              Median(track_ms));
  std::printf("| dlib 19.24 (HOG detector + shape_predictor_68_face_landmarks), pairs' offsets from frames 0-99 | %zu | %.2f | %.2f | %.2f | %.2f ms "
              "detect + %.3f ms predict |\n",
              theirs.size(), Mean(theirs), Percentile(theirs, 0.95),
              theirs.empty() ? NAN : *std::max_element(theirs.begin(), theirs.end()), Median(detect_ms),
              Median(predict_ms));
  std::printf("| dlib, its points as they are (no markup offsets) | %zu | %.2f | %.2f | %.2f | |\n", theirs_raw.size(),
              Mean(theirs_raw), Percentile(theirs_raw, 0.95),
              theirs_raw.empty() ? NAN : *std::max_element(theirs_raw.begin(), theirs_raw.end()));
  std::printf("\nours lost %d frames, dlib found no face on %d; ours on all %lld points: mean %.2f px, worst frame %.2f\n",
              ours_lost, theirs_missed, static_cast<long long>(nt), Mean(ours_all),
              ours_all.empty() ? NAN : *std::max_element(ours_all.begin(), ours_all.end()));
  std::printf("speed: our tracking %.1fx faster than dlib's predictor alone, %.0fx than detect + predict\n",
              Median(predict_ms) / Median(track_ms), (Median(detect_ms) + Median(predict_ms)) / Median(track_ms));
  return 0;
}
