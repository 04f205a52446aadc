// aam-track's batch mode: many inputs, one output each in a directory, run
// by child aam-track processes (--jobs at a time), with --resume.
//
// Why processes and not threads: each input is a whole GStreamer pipeline
// with its own main loop, signal watches, bus and error handling, as in a
// single run; a child is exactly a single run (the code users already rely
// on), so an input that crashes, hangs on a bad stream or leaks cannot take
// the others down, a signal reaches each pipeline through the same path as
// in a single run, and a child's stderr can be labelled with its input.
// The cost (a fork/exec and a model load per input) is small next to
// tracking a video.
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace aam::track {

struct BatchJob {
  std::string self;   // the aam-track executable run for each input
  std::string model;  // --model
  // Options every child gets as they were given (tracker settings).
  std::vector<std::string> child_args;
  std::vector<std::string> inputs;  // INPUT arguments
  std::vector<std::string> lists;   // --list files ('-' = stdin)
  std::string out_dir;              // --out-dir
  std::string video_kind;           // "", "mp4" or "mkv"
  int jobs = 1;                     // 0 = one per CPU
  bool resume = false;
  // The output name (without extension) of an input; see --help.
  std::function<std::string(const std::string&)> output_name;
};

// The inputs of a --list file, in order: one per line, '\r' before the '\n'
// dropped, blank lines and lines whose first non-blank character is '#'
// skipped. `path` "-" is stdin. Throws aam::Error naming the file (and the
// line of a NUL byte).
std::vector<std::string> ReadInputList(const std::string& path);

// Runs the batch and returns the exit status (0 every input OK or skipped,
// 1 any failed, 128 + N after signal N). Throws aam::Error / UsageError for
// a batch that cannot start (no inputs, two inputs with one output, an
// unusable --out-dir or --model), before any child runs.
int RunBatch(const BatchJob& job);

}  // namespace aam::track
