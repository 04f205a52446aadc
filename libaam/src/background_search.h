// The Tracker's asynchronous search for new objects (SearchMode::kAsync):
// one worker thread that runs Algorithm 1 over the latest frame handed to
// it, so the caller's thread only tracks. One request at a time and never a
// backlog: a frame offered while the worker is busy is not searched.
#pragma once

#include <atomic>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

#include "aam/initialiser.h"

namespace aam::internal {

class BackgroundSearch {
 public:
  // What a finished search found on frame `frame`: fits in that frame's
  // pixels, and per fit the index of the region it was found in (-1: the
  // whole frame).
  struct Result {
    std::vector<FitResult> found;
    std::vector<int> region;
    long long frame = -1;
  };

  // `nice` > 0 lowers the worker's scheduling priority (Linux: per thread),
  // so the threads that track win over a search when cores are short.
  BackgroundSearch(const Model& model, const InitOptions& init, const FitOptions& fit, int nice);
  // Cancels a running search and joins the worker.
  ~BackgroundSearch();
  BackgroundSearch(const BackgroundSearch&) = delete;
  BackgroundSearch& operator=(const BackgroundSearch&) = delete;

  // True when no search is pending or running and no result waits.
  bool idle() const;
  // Hands a frame over: copies `frame` (CV_8UC1/3) and `regions` (null or
  // empty: the whole frame, at Psi part `part`). Returns false, copying
  // nothing, when not idle(). Allocation-free once the frame size is steady.
  bool Submit(const cv::Mat& frame, const std::vector<Box>* regions, int part, int max_objects, long long frame_number);
  // A frame the caller has while the search runs (one it did not Submit):
  // copied when the worker asks for the latest frame to bring what it
  // found up to date (see Run()), else ignored. Allocation-free once the
  // frame size is steady.
  void Offer(const cv::Mat& frame, long long frame_number);
  // Moves a finished result into `out` (true), or returns false. Rethrows
  // an exception the search threw.
  bool Take(Result& out);
  // The running or pending search stops early and its result is dropped;
  // a waiting result is dropped. Returns at once (the worker may take a few
  // milliseconds more to become idle).
  void Cancel();

 private:
  enum class State { kIdle, kPending, kRunning, kDone };
  void Run();
  // Brings `result` (found on an older frame) to the newest frame Offer()ed.
  void CatchUp(Result& result);

  const Initialiser initialiser_;
  const Fitter fitter_;
  const int levels_, channels_, nice_;

  mutable std::mutex mu_;
  std::condition_variable wake_;
  State state_ = State::kIdle;  // guarded by mu_
  bool quit_ = false;           // guarded by mu_
  std::atomic<bool> cancel_{false};

  // The request: written by Submit() in kIdle, read by the worker in
  // kPending/kRunning.
  cv::Mat frame_;
  std::vector<Box> regions_;
  int part_ = 0, max_objects_ = 1;
  long long frame_number_ = -1;
  // The latest frame, when the worker asks for it (guarded by mu_).
  bool want_latest_ = false, have_latest_ = false;
  cv::Mat latest_;
  long long latest_number_ = -1;
  // The worker's own.
  ImagePyramid pyramid_;
  FitOptions refine_;
  FitWorkspace workspace_;
  // The result: written by the worker in kRunning, taken in kDone.
  Result result_;
  std::exception_ptr error_;

  std::thread worker_;  // last: started when everything above exists
};

}  // namespace aam::internal
