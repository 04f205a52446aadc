#include "background_search.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <utility>

namespace aam::internal {

BackgroundSearch::BackgroundSearch(const Model& model, const InitOptions& init, const FitOptions& fit, int nice)
    : initialiser_(model, init, fit), fitter_(model, fit), levels_(model.num_levels()), channels_(model.channels()), nice_(nice),
      refine_(fit) {
  refine_.max_iterations = init.final_iterations;
  worker_ = std::thread([this] { Run(); });
}

BackgroundSearch::~BackgroundSearch() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    quit_ = true;
    cancel_ = true;
  }
  wake_.notify_all();
  worker_.join();
}

bool BackgroundSearch::idle() const {
  std::lock_guard<std::mutex> lock(mu_);
  return state_ == State::kIdle;
}

bool BackgroundSearch::Submit(const cv::Mat& frame, const std::vector<Box>* regions, int part, int max_objects,
                              long long frame_number) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (state_ != State::kIdle) return false;
    // The worker reads the request only after state_ leaves kIdle, under
    // the same lock, so it may be written here.
    frame.copyTo(frame_);
    regions_.clear();
    if (regions != nullptr) regions_.assign(regions->begin(), regions->end());
    part_ = part;
    max_objects_ = max_objects;
    frame_number_ = frame_number;
    state_ = State::kPending;
  }
  wake_.notify_one();
  return true;
}

void BackgroundSearch::Offer(const cv::Mat& frame, long long frame_number) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!want_latest_) return;
    frame.copyTo(latest_);
    latest_number_ = frame_number;
    want_latest_ = false;
    have_latest_ = true;
  }
  wake_.notify_all();
}

bool BackgroundSearch::Take(Result& out) {
  std::exception_ptr error;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (state_ != State::kDone) return false;
    std::swap(out, result_);
    std::swap(error, error_);
    state_ = State::kIdle;
  }
  if (error) std::rethrow_exception(error);
  return true;
}

void BackgroundSearch::Cancel() {
  std::lock_guard<std::mutex> lock(mu_);
  switch (state_) {
    case State::kPending:
    case State::kDone:
      error_ = nullptr;
      state_ = State::kIdle;
      break;
    case State::kRunning:
      cancel_ = true;  // the worker drops its result and goes idle
      break;
    case State::kIdle:
      break;
  }
}

namespace {

Box Grow(const Box& b, double f) {
  return {b.x - 0.5 * (f - 1) * b.width, b.y - 0.5 * (f - 1) * b.height, b.width * f, b.height * f};
}

// How long the worker waits for the caller's next frame (a live stream
// that stalls): the result is then handed over as it is.
constexpr auto kLatestFrameWait = std::chrono::milliseconds(200);

}  // namespace

// The objects moved while the search ran (a search can take several frame
// intervals): each is refined on the newest frame and, when that fit fails
// (it moved far), searched for again around where it was (up to half its
// size away: the region search takes the scale from the box, so the box is
// not grown more); then once more on the frame after, so the caller's
// final refinement has at most a frame or two of motion to cover.
void BackgroundSearch::CatchUp(Result& result) {
  for (int step = 0; step < 2 && !result.found.empty(); ++step) {
    {
      std::unique_lock<std::mutex> lock(mu_);
      want_latest_ = true;
      have_latest_ = false;
      wake_.wait_for(lock, kLatestFrameWait, [this] { return have_latest_ || cancel_ || quit_; });
      want_latest_ = false;
      if (!have_latest_) return;
      have_latest_ = false;
      std::swap(frame_, latest_);
      result.frame = latest_number_;
    }
    pyramid_.Build(frame_, levels_, channels_);
    size_t kept = 0;
    for (size_t k = 0; k < result.found.size() && !cancel_; ++k) {
      FitResult& f = result.found[k];
      FitResult r;
      fitter_.Fit(pyramid_, f.state, refine_, workspace_, &r);
      if (r.passed_quality) {
        f = std::move(r);
      } else {
        if (step > 0) continue;
        SearchArea around;
        around.region = Grow(BoundingBox(f.shape_in_image), 1.2);  // positions +- half a box
        around.max_objects = 1;
        around.cancel = &cancel_;
        std::vector<FitResult> again = initialiser_.Detect(pyramid_, initialiser_.options(), around);
        if (again.empty()) continue;
        f = std::move(again[0]);
      }
      result.found[kept] = std::move(f);
      result.region[kept] = result.region[k];
      ++kept;
    }
    result.found.resize(kept);
    result.region.resize(kept);
  }
}

void BackgroundSearch::Run() {
#ifdef __linux__
  // Linux scheduling priorities are per thread; the search's own worker
  // threads (InitOptions.threads) inherit it.
  if (nice_ > 0) setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), nice_);
#endif
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    wake_.wait(lock, [this] { return quit_ || state_ == State::kPending; });
    if (quit_) return;
    state_ = State::kRunning;
    cancel_ = false;
    lock.unlock();

    Result result;
    std::exception_ptr error;
    try {
      result.frame = frame_number_;
      pyramid_.Build(frame_, levels_, channels_);
      if (regions_.empty()) {
        SearchArea whole;
        whole.part = part_;
        whole.max_objects = max_objects_;
        whole.cancel = &cancel_;
        result.found = initialiser_.Detect(pyramid_, initialiser_.options(), whole);
        result.region.assign(result.found.size(), -1);
      } else {
        for (size_t k = 0; k < regions_.size() && !cancel_; ++k) {
          SearchArea area;
          area.region = regions_[k];
          area.max_objects = 1;
          area.cancel = &cancel_;
          for (FitResult& f : initialiser_.Detect(pyramid_, initialiser_.options(), area)) {
            result.found.push_back(std::move(f));
            result.region.push_back(static_cast<int>(k));
          }
        }
      }
      if (!result.found.empty()) CatchUp(result);
    } catch (...) {
      error = std::current_exception();
    }

    lock.lock();
    if (cancel_ || quit_) {
      state_ = State::kIdle;
    } else {
      result_ = std::move(result);
      error_ = error;
      state_ = State::kDone;
    }
  }
}

}  // namespace aam::internal
