// Shared pieces of the command-line tools: argument parsing, error
// reporting, the model summary printer, drawing and small I/O helpers.
#pragma once

#include <array>
#include <chrono>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "aam/error.h"
#include "aam/model.h"
#include "aam/shape.h"

namespace aam::tools {

// A progress bar on stderr, drawn only when stderr is a terminal.
class ProgressBar {
 public:
  explicit ProgressBar(std::string label);
  ~ProgressBar();
  void Update(const std::string& stage, double fraction);
  void Done();

 private:
  std::string label_;
  bool tty_;
  int last_permille_ = -1;
  std::string last_stage_;
};

// A mistake on the command line; ReportError adds a "Try --help" hint.
class UsageError : public Error {
 public:
  explicit UsageError(const std::string& what) : Error(what) {}
};

// Prints "<tool>: error: <message>" (plus a --help hint for a UsageError)
// to stderr and returns the exit status 1.
int ReportError(const char* tool, const std::exception& e);

// A tool's main(): calls run(argc, argv) and turns any exception into
// ReportError's message and exit status.
int RunMain(const char* tool, int (*run)(int, char**), int argc, char** argv);

// Walks argv. Typical use:
//   for (ArgList args(argc, argv); args.Next();) {
//     if (args.Is("--levels")) levels = ParseInt(args.arg(), args.Value());
//     else if (args.IsOption()) throw UsageError("unknown option " + args.arg());
//     else inputs.push_back(args.arg());
//   }
class ArgList {
 public:
  ArgList(int argc, char** argv, int first = 1) : argc_(argc), argv_(argv), i_(first - 1) {}
  bool Next() {
    if (++i_ >= argc_) return false;
    arg_ = argv_[i_];
    return true;
  }
  const std::string& arg() const { return arg_; }
  bool Is(const char* name) const { return arg() == name; }
  // An argument starting with '-' (but not "-" alone).
  bool IsOption() const { return arg().size() > 1 && arg()[0] == '-'; }
  // The value following the current option; throws UsageError when absent.
  std::string Value();

 private:
  int argc_;
  char** argv_;
  int i_;
  std::string arg_;
};

// Parses a whole string as a number; throws UsageError naming the option.
double ParseDouble(const std::string& option, const std::string& text);
int ParseInt(const std::string& option, const std::string& text);
// Same, also requiring lo <= value <= hi.
double ParseDouble(const std::string& option, const std::string& text, double lo, double hi);
int ParseInt(const std::string& option, const std::string& text, int lo, int hi);
// "X,Y,W,H" in pixels with W, H > 0.
Box ParseBox(const std::string& option, const std::string& text);
// A list of non-negative integers: comma-separated items, each "N", "A-B"
// (inclusive) or "..." continuing the step of the two items before it up to
// the item after it ("0,10,...,90" = 0,10,20,...,90).
std::vector<int> ParseIndexList(const std::string& option, const std::string& text);

// Images named by inputs: files are taken as they are, directories
// contribute their .jpg/.jpeg/.png/.bmp/.pgm/.ppm files sorted by name (the
// same rule as aam::LoadTrainingSet). Throws aam::Error naming a missing
// input, an input that is neither a directory nor a regular file (a FIFO is
// never opened) or an empty directory.
std::vector<std::string> ExpandImageInputs(const std::vector<std::string>& inputs);

// Reads an image as 8-bit BGR (or grey when `grey`) with aam::ReadImage's
// checks (at most aam::kMaxImagePixels = 50 megapixels, refused from the
// header before decoding); throws aam::Error naming the file.
cv::Mat ReadImage(const std::string& path, bool grey = false);
// Throws aam::Error unless `path` is a regular file: "no such file", "is a
// directory", "is not a regular file (a FIFO)". Only stats the path, so a
// FIFO is never opened (that would block until a writer appears).
void CheckRegularFile(const std::string& path);
// Writes an image (format from the extension); throws aam::Error naming the file.
void WriteImage(const std::string& path, const cv::Mat& image);
// Throws aam::Error when `path` could not be created because its directory
// is missing (checked before long computations).
void CheckOutputDirectory(const std::string& option, const std::string& path);

// Prints what `aam-info` shows: sizes, variance kept by each PCA and the
// calibration of every level.
void PrintModelSummary(std::FILE* out, const ModelSummary& summary);

// A copy of `image` as 8-bit BGR.
cv::Mat ToBgr(const cv::Mat& image);
// Draws every triangle edge of the mesh once (anti-aliased, sub-pixel).
void DrawMesh(cv::Mat& bgr, const Shape& points, const std::vector<std::array<int, 3>>& triangles,
              const cv::Scalar& colour, int thickness = 1);
// Draws the landmarks as filled dots.
void DrawPoints(cv::Mat& bgr, const Shape& points, const cv::Scalar& colour, int radius = 2);
// Text with a dark outline so it reads on any background.
void DrawLabel(cv::Mat& bgr, const std::string& text, cv::Point origin, double font_scale = 0.5,
               const cv::Scalar& colour = cv::Scalar(255, 255, 255));

// Wall-clock seconds since construction.
class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  double Seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace aam::tools
