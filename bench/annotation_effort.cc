// The annotation-effort benchmark of aam-annotate (issue 11): a scripted
// user answers from the ground truth.
//
//   talking: on the FGNet talking face, frame 0 is annotated by hand (68
//     clicks); then, repeatedly, suggest picks the next frame among 0-99,
//     the proposal is taken, and every point more than 2 px from the truth
//     costs one click and is set to the truth. After each frame the interim
//     model (the library's default BuildOptions, what `aam-build DIR` does)
//     tracks frames 100-199 from automatic initialisation (aam::Tracker
//     defaults): clicks against tracking error. The baseline, in the same
//     run: frames 0, 10, ..., 90 annotated by hand (680 clicks).
//   imm: IMM persons 25-30, six images each, the shipped face model (built
//     without them) as seed; clicks per image in the order suggest picks.
//   proposals: the accuracy of the flow proposals at 1, 5 and 10 frames'
//     distance and of the interim-model proposals after 2, 3 and 5
//     annotated frames (mean and 95th percentile point error).
//
// Uses aam::annotate::Proposer, the code behind `aam-annotate propose` and
// `suggest`, in process (the subcommands rebuild the model per call).
// Reads ../shared/data (or $AAM_DATA_DIR); exits 77 when it is absent.
// Writes out/annotation_effort/{talking.csv,imm.csv,proposals.csv,talking.png}.
//
//   build/bench/bench_annotation_effort [--data DIR] [--out DIR] [--part talking|imm|proposals|all]
//                                       [--max-frames N] [--first FRAME]
// (--first: the frame annotated by hand first, 0 in the protocol; frame 0's
// hand annotation follows a markup 3.8 px away from that of frames 1-199.)
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "aam/annotation_io.h"
#include "aam/error.h"
#include "aam/image_io.h"
#include "aam/model.h"
#include "aam/model_builder.h"
#include "aam/tracker.h"
#include "proposer.h"

namespace {

namespace fs = std::filesystem;
using aam::Shape;
using aam::annotate::Annotated;
using aam::annotate::Proposal;
using aam::annotate::ProposalSource;
using aam::annotate::Proposer;

constexpr double kClickPx = 2.0;  // a point farther than this from the truth is clicked

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

std::string TalkingImage(const fs::path& dir, int i) {
  char name[64];
  std::snprintf(name, sizeof name, "images/franck_%05d.jpg", i);
  return (dir / name).string();
}

std::string TalkingPts(const fs::path& dir, int i) {
  char name[64];
  std::snprintf(name, sizeof name, "points/franck_%05d.pts", i);
  return (dir / name).string();
}

std::vector<double> PointErrors(const Shape& a, const Shape& b) {
  std::vector<double> e(a.cols());
  for (Eigen::Index i = 0; i < a.cols(); ++i) e[i] = (a.col(i) - b.col(i)).norm();
  return e;
}

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / v.size();
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(std::ceil(p * v.size())) - 1);
  return v[k];
}

// The scripted user: clicks every point more than kClickPx from the truth,
// setting it to the truth. Returns the clicks; `shape` becomes the answer.
int Correct(Shape& shape, const Shape& truth) {
  if (shape.cols() != truth.cols()) {
    shape = truth;
    return static_cast<int>(truth.cols());
  }
  int clicks = 0;
  for (Eigen::Index i = 0; i < truth.cols(); ++i) {
    if ((shape.col(i) - truth.col(i)).norm() > kClickPx) {
      shape.col(i) = truth.col(i);
      ++clicks;
    }
  }
  return clicks;
}

struct TrackScore {
  double mean = 0, worst = 0;
  int lost = 0;
  double ms_build = 0;
};

TrackScore TrackTalking(const aam::Model& model, const std::vector<cv::Mat>& frames,
                        const std::vector<Shape>& truth) {
  aam::Tracker tracker(model);
  TrackScore s;
  double sum = 0;
  int n = 0;
  for (size_t k = 0; k < frames.size(); ++k) {
    const std::vector<aam::TrackedObject>& objs = tracker.Process(frames[k]);
    if (objs.empty() || objs[0].state == aam::TrackState::kLost) {
      ++s.lost;
      continue;
    }
    const double e = Mean(PointErrors(objs[0].fit.shape_in_image, truth[k]));
    sum += e;
    ++n;
    s.worst = std::max(s.worst, e);
  }
  s.mean = n > 0 ? sum / n : 0;
  return s;
}

aam::Model Build(const std::vector<Annotated>& annotated, const aam::BuildOptions& options) {
  aam::TrainingSet ts;
  for (const Annotated& a : annotated) ts.samples.push_back({a.image, aam::ReadImage(a.image), a.shape});
  return aam::BuildModel(ts, options);
}

// The person-specific settings of `aam-eval talking` (README, "Fitting and
// tracking"): what made ten hand-annotated frames track at 2.99 px.
aam::BuildOptions PersonSpecific() {
  aam::BuildOptions o;
  o.shape_variance = 0.99;
  o.combined_variance = 0.99;
  o.texture_variance = 0.98;
  o.max_combined_modes = 0;  // as before the default cap of 6
  return o;
}

struct CurvePoint {
  int frames = 0, clicks = 0;
  TrackScore score;     // the model with the library's default BuildOptions
  TrackScore specific;  // the model with PersonSpecific()
};

// Clicks (x) against tracking error (y), with the 3 px target and the
// hand-annotation baseline.
void DrawCurve(const std::string& path, const std::vector<CurvePoint>& curve, const CurvePoint& baseline) {
  const int w = 640, h = 400, left = 60, right = 20, top = 30, bottom = 50;
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  double max_clicks = baseline.clicks, max_err = 6;
  for (const CurvePoint& c : curve) {
    max_clicks = std::max<double>(max_clicks, c.clicks);
    max_err = std::max({max_err, std::ceil(c.score.mean), std::ceil(c.specific.mean)});
  }
  max_clicks = std::ceil(max_clicks / 100.0) * 100;
  auto px = [&](double clicks, double err) {
    return cv::Point(left + static_cast<int>((w - left - right) * clicks / max_clicks),
                     h - bottom - static_cast<int>((h - top - bottom) * err / max_err));
  };
  const cv::Scalar grey(200, 200, 200), black(0, 0, 0);
  for (int e = 0; e <= max_err; ++e) {
    cv::line(img, px(0, e), px(max_clicks, e), grey, 1);
    cv::putText(img, std::to_string(e), px(0, e) + cv::Point(-25, 5), cv::FONT_HERSHEY_SIMPLEX, 0.45, black, 1,
                cv::LINE_AA);
  }
  for (int c = 0; c <= max_clicks; c += 100) {
    cv::line(img, px(c, 0), px(c, max_err), grey, 1);
    cv::putText(img, std::to_string(c), px(c, 0) + cv::Point(-12, 20), cv::FONT_HERSHEY_SIMPLEX, 0.45, black, 1,
                cv::LINE_AA);
  }
  cv::line(img, px(0, 3), px(max_clicks, 3), cv::Scalar(0, 0, 220), 1, cv::LINE_AA);
  cv::putText(img, "target 3 px", px(max_clicks, 3) + cv::Point(-95, -6), cv::FONT_HERSHEY_SIMPLEX, 0.45,
              cv::Scalar(0, 0, 220), 1, cv::LINE_AA);
  auto series = [&](bool specific, const cv::Scalar& colour, const char* label, int row) {
    auto err = [&](const CurvePoint& c) { return specific ? c.specific.mean : c.score.mean; };
    auto lost = [&](const CurvePoint& c) { return specific ? c.specific.lost : c.score.lost; };
    for (size_t k = 0; k < curve.size(); ++k) {
      const cv::Point p = px(curve[k].clicks, err(curve[k]));
      // Lines join only points where every frame was tracked.
      if (k > 0 && lost(curve[k]) == 0 && lost(curve[k - 1]) == 0)
        cv::line(img, px(curve[k - 1].clicks, err(curve[k - 1])), p, colour, 2, cv::LINE_AA);
      // A hollow dot: the tracker lost some of frames 100-199 (the mean is over the rest).
      cv::circle(img, p, 4, colour, lost(curve[k]) > 0 ? 1 : cv::FILLED, cv::LINE_AA);
    }
    const cv::Point b = px(baseline.clicks, err(baseline));
    cv::drawMarker(img, b, colour, cv::MARKER_SQUARE, 10, 2);
    cv::putText(img, label, cv::Point(left + 10, top + 15 + 18 * row), cv::FONT_HERSHEY_SIMPLEX, 0.45, colour, 1,
                cv::LINE_AA);
  };
  series(false, cv::Scalar(0, 140, 0), "model: aam-build defaults", 0);
  series(true, cv::Scalar(200, 80, 0), "model: --shape/combined-variance 0.99 --texture-variance 0.98", 1);
  cv::putText(img, "squares: frames 0,10,...,90 by hand (680 clicks); hollow: frames lost, mean of the rest",
              cv::Point(left + 10, top + 15 + 18 * 2), cv::FONT_HERSHEY_SIMPLEX, 0.4, black, 1, cv::LINE_AA);
  cv::putText(img, "clicks (points > 2 px from the truth)", cv::Point(w / 2 - 150, h - 12),
              cv::FONT_HERSHEY_SIMPLEX, 0.5, black, 1, cv::LINE_AA);
  cv::putText(img, "tracking error, frames 100-199 (px)", cv::Point(5, 18), cv::FONT_HERSHEY_SIMPLEX, 0.5, black, 1,
              cv::LINE_AA);
  cv::imwrite(path, img, {cv::IMWRITE_PNG_COMPRESSION, 9});
}

int RunTalking(const fs::path& data, const fs::path& out, int max_frames, int first) {
  const fs::path dir = data / "talking_face";
  std::vector<Shape> truth(200);
  for (int i = 0; i < 200; ++i) truth[i] = aam::ReadPts(TalkingPts(dir, i)).points;
  std::vector<cv::Mat> test_frames;
  std::vector<Shape> test_truth;
  for (int i = 100; i < 200; ++i) {
    test_frames.push_back(aam::ReadImage(TalkingImage(dir, i)));
    test_truth.push_back(truth[i]);
  }
  std::vector<std::string> candidates;
  for (int i = 0; i < 100; ++i) candidates.push_back(TalkingImage(dir, i));

  // The baseline: ten frames by hand.
  auto t0 = std::chrono::steady_clock::now();
  std::vector<Annotated> hand;
  for (int i = 0; i <= 90; i += 10) hand.push_back({TalkingImage(dir, i), truth[i]});
  CurvePoint baseline;
  baseline.frames = 10;
  baseline.clicks = 680;
  baseline.score = TrackTalking(Build(hand, aam::BuildOptions()), test_frames, test_truth);
  baseline.specific = TrackTalking(Build(hand, PersonSpecific()), test_frames, test_truth);
  std::printf("baseline: frames 0,10,...,90 by hand, 680 clicks: tracking mean %.2f px, worst %.2f, lost %d "
              "(defaults); %.2f px, worst %.2f, lost %d (person-specific) (%.1f s)\n",
              baseline.score.mean, baseline.score.worst, baseline.score.lost, baseline.specific.mean,
              baseline.specific.worst, baseline.specific.lost, Seconds(t0));

  std::printf("\n| frames | frame added | source | clicks for it | clicks in total | tracking, defaults: mean (px) / worst / lost | person-specific: mean / worst / lost |\n");
  std::printf("|---|---|---|---|---|---|---|\n");
  std::vector<Annotated> annotated{{TalkingImage(dir, first), truth[first]}};
  int clicks = 68;
  std::printf("| 1 | %d | by hand | 68 | 68 | — | — |\n", first);
  std::vector<CurvePoint> curve;
  std::ofstream csv(out / "talking.csv");
  csv << "frames,frame,source,clicks_frame,clicks_total,track_mean_px,track_worst_px,lost,"
         "specific_mean_px,specific_worst_px,specific_lost\n";
  csv << "1," << first << ",hand,68,68,,,,,,\n";
  Proposer proposer;
  double suggest_s = 0, propose_s = 0, update_s = 0, track_s = 0;
  while (static_cast<int>(annotated.size()) < max_frames) {
    auto t = std::chrono::steady_clock::now();
    proposer.Update(annotated);
    update_s += Seconds(t);
    t = std::chrono::steady_clock::now();
    const std::vector<std::string> next = proposer.Suggest(candidates, 1);
    suggest_s += Seconds(t);
    if (next.empty()) break;
    const int frame = std::stoi(fs::path(next[0]).stem().string().substr(7));
    t = std::chrono::steady_clock::now();
    Proposal p = proposer.Propose(next[0]);
    propose_s += Seconds(t);
    const int c = Correct(p.shape, truth[frame]);
    clicks += c;
    annotated.push_back({next[0], p.shape});
    // The model of the frames so far (the next Update() builds the same).
    t = std::chrono::steady_clock::now();
    CurvePoint point;
    point.frames = static_cast<int>(annotated.size());
    point.clicks = clicks;
    point.score = TrackTalking(Build(annotated, aam::BuildOptions()), test_frames, test_truth);
    point.specific = TrackTalking(Build(annotated, PersonSpecific()), test_frames, test_truth);
    track_s += Seconds(t);
    curve.push_back(point);
    std::printf("| %d | %d | %s | %d | %d | %.2f / %.2f / %d | %.2f / %.2f / %d |\n", point.frames, frame,
                aam::annotate::ProposalSourceName(p.source), c, clicks, point.score.mean, point.score.worst,
                point.score.lost, point.specific.mean, point.specific.worst, point.specific.lost);
    std::fflush(stdout);
    csv << point.frames << "," << frame << "," << aam::annotate::ProposalSourceName(p.source) << "," << c << ","
        << clicks << "," << point.score.mean << "," << point.score.worst << "," << point.score.lost << ","
        << point.specific.mean << "," << point.specific.worst << "," << point.specific.lost << "\n";
  }
  std::printf("\ntime: update %.1f s, suggest %.1f s, propose %.1f s, build + track %.1f s\n", update_s, suggest_s,
              propose_s, track_s);
  for (bool specific : {false, true}) {
    const CurvePoint* reached = nullptr;
    for (const CurvePoint& c : curve) {
      const TrackScore& t = specific ? c.specific : c.score;
      if (t.mean <= 3.0 && t.lost == 0) {
        reached = &c;
        break;
      }
    }
    const char* which = specific ? "person-specific options" : "default options";
    if (reached)
      std::printf("%s: mean tracking error <= 3.0 px (no loss) first reached with %d frames, %d clicks (target <= 200)\n",
                  which, reached->frames, reached->clicks);
    else
      std::printf("%s: mean tracking error <= 3.0 px (no loss) not reached within %d frames\n", which, max_frames);
  }
  DrawCurve((out / "talking.png").string(), curve, baseline);
  std::printf("wrote %s and %s\n", (out / "talking.csv").c_str(), (out / "talking.png").c_str());
  return 0;
}

// IMM person `person`'s images (NN-K{m,f}.jpg, K = 1..6) and their
// annotated points, in that order.
void PersonImages(const fs::path& dir, int person, std::vector<std::string>& paths, std::vector<Shape>& truths) {
  for (int k = 1; k <= 6; ++k) {
    for (const char* sex : {"m", "f"}) {
      char name[32];
      std::snprintf(name, sizeof name, "%02d-%d%s", person, k, sex);
      const fs::path image = dir / (std::string(name) + ".jpg");
      if (!fs::exists(image)) continue;
      const cv::Mat m = aam::ReadImage(image.string());
      paths.push_back(image.string());
      truths.push_back(aam::ReadAsf((dir / (std::string(name) + ".asf")).string(), m.cols, m.rows).points);
    }
  }
}

int RunImm(const fs::path& data, const fs::path& out) {
  const fs::path dir = data / "imm_face_db";
  const aam::Model seed = aam::Model::Load(aam::ResolveModelPath("face"));
  std::ofstream csv(out / "imm.csv");
  csv.precision(4);
  csv << "person,order,image,source,clicks\n";
  std::printf("\n| person | clicks per image, in the order suggest picks (source) | total | by hand | mean proposal error (px) |\n|---|---|---|---|---|\n");
  int all = 0, images = 0;
  std::vector<double> all_errors;
  std::vector<int> by_order(6, 0);
  for (int person = 25; person <= 30; ++person) {
    std::vector<std::string> paths;
    std::vector<Shape> truths;
    PersonImages(dir, person, paths, truths);
    std::map<std::string, Shape> truth;
    for (size_t i = 0; i < paths.size(); ++i) truth[paths[i]] = truths[i];
    Proposer proposer(seed);
    std::vector<Annotated> annotated;
    std::string row;
    int total = 0;
    std::vector<double> person_errors;
    for (size_t order = 0; order < paths.size(); ++order) {
      proposer.Update(annotated);
      const std::vector<std::string> next = proposer.Suggest(paths, 1);
      if (next.empty()) break;
      Proposal p = proposer.Propose(next[0]);
      if (p.shape.cols() == truth[next[0]].cols()) {
        const std::vector<double> e = PointErrors(p.shape, truth[next[0]]);
        person_errors.insert(person_errors.end(), e.begin(), e.end());
      }
      const int c = Correct(p.shape, truth[next[0]]);
      total += c;
      by_order[order] += c;
      annotated.push_back({next[0], p.shape});
      const std::string stem = fs::path(next[0]).stem().string();
      char cell[96];
      std::snprintf(cell, sizeof cell, "%s%s %d (%s)", order ? ", " : "", stem.c_str(), c,
                    aam::annotate::ProposalSourceName(p.source));
      row += cell;
      csv << person << "," << order + 1 << "," << stem << "," << aam::annotate::ProposalSourceName(p.source) << ","
          << c << "\n";
    }
    all += total;
    images += static_cast<int>(annotated.size());
    std::printf("| %02d | %s | %d | %d | %.2f |\n", person, row.c_str(), total, 58 * static_cast<int>(annotated.size()),
                Mean(person_errors));
    all_errors.insert(all_errors.end(), person_errors.begin(), person_errors.end());
    std::fflush(stdout);
  }
  std::printf("\nall: %d clicks for %d images (%.1f per image; by hand %d); proposal error mean %.2f px, "
              "95th percentile %.2f px\nmean clicks by order:", all, images,
              images ? static_cast<double>(all) / images : 0.0, 58 * images, Mean(all_errors),
              Percentile(all_errors, 0.95));
  for (int k = 0; k < 6; ++k) std::printf(" %.1f", by_order[k] / 6.0);
  std::printf("\n");

  // The person-specific model: each image left out in turn, the model of the
  // person's five others (as annotated) against the shipped seed on it.
  std::printf("\nleave-one-out per person (model of the 5 other images vs the seed), mean point error / "
              "inter-ocular distance, on the images where the person's model passes its quality test:\n"
              "| person | passed | person-specific | seed (face.aam) |\n|---|---|---|---|\n");
  double all_specific = 0, all_seed = 0;
  int n_all = 0;
  for (int person = 25; person <= 30; ++person) {
    std::vector<std::string> paths;
    std::vector<Shape> truths;
    PersonImages(dir, person, paths, truths);
    double specific = 0, seeded = 0;
    int n = 0;  // images where the person's model passes its quality test from the seed's start
    for (size_t h = 0; h < paths.size(); ++h) {
      std::vector<Annotated> others;
      for (size_t k = 0; k < paths.size(); ++k)
        if (k != h) others.push_back({paths[k], truths[k]});
      Proposer proposer(seed);
      proposer.Update(others);
      const Shape& t = truths[h];
      // Inter-ocular distance: the eye centres, points 13-20 and 21-28.
      const double iod = (t.middleCols(13, 8).rowwise().mean() - t.middleCols(21, 8).rowwise().mean()).norm();
      const Proposal a = proposer.ProposeFrom(paths[h], ProposalSource::kInterimModel);
      const Proposal b = proposer.ProposeFrom(paths[h], ProposalSource::kSeedModel);
      if (a.shape.cols() != t.cols() || b.shape.cols() != t.cols()) {
        continue;
      }
      specific += Mean(PointErrors(a.shape, t)) / iod;
      seeded += Mean(PointErrors(b.shape, t)) / iod;
      ++n;
    }
    if (n > 0)
      std::printf("| %02d | %d of %zu | %.3f | %.3f |\n", person, n, paths.size(), specific / n, seeded / n);
    else
      std::printf("| %02d | 0 of %zu | — | — |\n", person, paths.size());
    std::fflush(stdout);
    all_specific += specific;
    all_seed += seeded;
    n_all += n;
  }
  std::printf("| all | %d of 36 | %.3f | %.3f |\n", n_all, n_all ? all_specific / n_all : 0.0,
              n_all ? all_seed / n_all : 0.0);
  return 0;
}

int RunProposals(const fs::path& data, const fs::path& out) {
  const fs::path dir = data / "talking_face";
  std::vector<Shape> truth(100);
  for (int i = 0; i < 100; ++i) truth[i] = aam::ReadPts(TalkingPts(dir, i)).points;
  std::ofstream csv(out / "proposals.csv");
  csv << "what,n,mean_px,p95_px,points_over_2px_per_frame\n";
  std::printf("\n| proposal | frames | mean (px) | 95th pct (px) | points > 2 px per frame |\n|---|---|---|---|---|\n");
  auto report = [&](const std::string& what, const std::vector<double>& errors, int frames) {
    if (std::getenv("AAM_BENCH_POINTS")) {  // which landmarks miss by more than 2 px
      std::vector<int> by_point(68, 0);
      for (size_t k = 0; k < errors.size(); ++k) by_point[k % 68] += errors[k] > kClickPx;
      std::printf("  over 2 px by point:");
      for (int i = 0; i < 68; ++i) std::printf(" %d:%d", i, by_point[i]);
      std::printf("\n");
    }
    int over = 0;
    for (double e : errors) over += e > kClickPx;
    std::printf("| %s | %d | %.2f | %.2f | %.1f |\n", what.c_str(), frames, Mean(errors), Percentile(errors, 0.95),
                frames ? static_cast<double>(over) / frames : 0.0);
    csv << what << "," << frames << "," << Mean(errors) << "," << Percentile(errors, 0.95) << ","
        << (frames ? static_cast<double>(over) / frames : 0.0) << "\n";
    std::fflush(stdout);
  };
  // Flow from one annotated frame s to s + d, s = 0, 10, ..., 80.
  for (int d : {1, 5, 10}) {
    std::vector<double> errors;
    int frames = 0;
    for (int s = 0; s <= 80; s += 10) {
      Proposer proposer;
      proposer.Update({{TalkingImage(dir, s), truth[s]}});
      const Proposal p = proposer.ProposeFrom(TalkingImage(dir, s + d), ProposalSource::kFlow);
      if (p.shape.cols() == 0) continue;
      const std::vector<double> e = PointErrors(p.shape, truth[s + d]);
      errors.insert(errors.end(), e.begin(), e.end());
      ++frames;
    }
    report("flow, " + std::to_string(d) + " frame" + (d > 1 ? "s" : "") + " away (from 0, 10, ..., 80)", errors,
           frames);
  }
  // The interim model after 2, 3 and 5 annotated frames spread over 0-99,
  // on every 7th other frame; the flow proposal on the same frames.
  const std::vector<std::vector<int>> sets = {{0, 50}, {0, 33, 66}, {0, 25, 50, 75}, {0, 20, 40, 60, 80}, {0, 14, 28, 42, 56, 70, 84}};
  for (const std::vector<int>& set : sets) {
    std::vector<Annotated> annotated;
    std::string names;
    for (int i : set) {
      annotated.push_back({TalkingImage(dir, i), truth[i]});
      names += (names.empty() ? "" : ", ") + std::to_string(i);
    }
    Proposer proposer;
    proposer.Update(annotated);
    std::vector<double> model_errors, flow_errors, chosen_errors;
    int frames = 0;
    for (int i = 3; i < 100; i += 7) {
      if (std::find(set.begin(), set.end(), i) != set.end()) continue;
      const Proposal m = proposer.ProposeFrom(TalkingImage(dir, i), ProposalSource::kInterimModel);
      const Proposal f = proposer.ProposeFrom(TalkingImage(dir, i), ProposalSource::kFlow);
      const Proposal c = proposer.Propose(TalkingImage(dir, i));
      // A source without a proposal counts as every point clicked: the
      // truth's distance from nothing is not defined, so it is left out
      // and said.
      if (m.shape.cols() == 0 || f.shape.cols() == 0) {
        std::printf("(frame %d: %s has no proposal)\n", i, m.shape.cols() == 0 ? "the interim model" : "flow");
        continue;
      }
      const std::vector<double> em = PointErrors(m.shape, truth[i]), ef = PointErrors(f.shape, truth[i]),
                                ec = PointErrors(c.shape, truth[i]);
      model_errors.insert(model_errors.end(), em.begin(), em.end());
      flow_errors.insert(flow_errors.end(), ef.begin(), ef.end());
      chosen_errors.insert(chosen_errors.end(), ec.begin(), ec.end());
      ++frames;
    }
    const std::string n = std::to_string(set.size());
    report("interim model, " + n + " annotated (" + names + ")", model_errors, frames);
    report("flow from the nearest of the same " + n, flow_errors, frames);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const char* env = std::getenv("AAM_DATA_DIR");
  fs::path data = env ? env : "../shared/data";
  fs::path out = "out/annotation_effort";
  std::string part = "all";
  int max_frames = 12;
  int first = 0;  // the frame annotated by hand first (the protocol's is 0)
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--data" && i + 1 < argc) data = argv[++i];
    else if (a == "--out" && i + 1 < argc) out = argv[++i];
    else if (a == "--part" && i + 1 < argc) part = argv[++i];
    else if (a == "--max-frames" && i + 1 < argc) max_frames = std::max(2, std::atoi(argv[++i]));
    else if (a == "--first" && i + 1 < argc) first = std::clamp(std::atoi(argv[++i]), 0, 99);
    else {
      std::fprintf(stderr,
                   "usage: bench_annotation_effort [--data DIR] [--out DIR] [--part talking|imm|proposals|all] "
                   "[--max-frames N] [--first FRAME]\n");
      return 2;
    }
  }
  if (part != "all" && part != "talking" && part != "imm" && part != "proposals") {
    std::fprintf(stderr, "bench_annotation_effort: --part %s: expected talking, imm, proposals or all\n", part.c_str());
    return 2;
  }
  if (!fs::is_directory(data / "talking_face") || !fs::is_directory(data / "imm_face_db")) {
    std::printf("bench_annotation_effort: %s (talking_face/, imm_face_db/) is absent: skipped\n", data.c_str());
    return 77;
  }
  try {
    fs::create_directories(out);
    std::printf("bench_annotation_effort: data %s, out %s\n", data.c_str(), out.c_str());
    if (part == "all" || part == "proposals") RunProposals(data, out);
    if (part == "all" || part == "talking") RunTalking(data, out, max_frames, first);
    if (part == "all" || part == "imm") RunImm(data, out);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_annotation_effort: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
