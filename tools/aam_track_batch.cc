// aam-track's batch mode (see aam_track_batch.h): the parent process. It
// never touches GStreamer: it checks the batch, then runs one child
// `aam-track --batch-child ... --out DIR/NAME.json -- INPUT` per input,
// at most `jobs` at once, relays their stderr labelled with the input and
// prints a status line per input, a progress line and a summary.
#include "aam_track_batch.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "aam/error.h"
#include "tool_common.h"

namespace aam::track {
namespace {

namespace fs = std::filesystem;
using aam::tools::UsageError;
using Clock = std::chrono::steady_clock;

constexpr size_t kMaxShownBytes = 256;
constexpr char kTempInfix[] = ".aam-track-";  // .NAME.aam-track-PID
constexpr char kStatusPrefix[] = "aam-track-status ";

std::string Shown(const std::string& s) {
  if (s.size() <= kMaxShownBytes) return s;
  return s.substr(0, kMaxShownBytes) + "... (" + std::to_string(s.size()) + " bytes)";
}

// The write end of the self-pipe the signal handler writes the signal
// number to; the main loop polls the read end.
int g_signal_pipe = -1;

void OnSignal(int signum) {
  const int saved = errno;
  const unsigned char byte = static_cast<unsigned char>(signum);
  if (write(g_signal_pipe, &byte, 1) < 0) {
    // The pipe is full: signals are already pending, nothing is lost.
  }
  errno = saved;
}

struct Input {
  std::string path;   // as given
  std::string json;   // DIR/NAME.json
  std::string video;  // DIR/NAME.mp4|.mkv, or ""
};

enum class Outcome { kOk, kSkipped, kFailed, kInterrupted, kNotRun };

struct Child {
  size_t index = 0;
  pid_t pid = -1;
  int out_fd = -1, err_fd = -1;  // its stdout (status) and stderr
  std::string out_text, err_partial;
  std::string first_error;
  Clock::time_point started;
};

bool IsRegular(const std::string& path) {
  struct stat st;
  return stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

bool ProcessAlive(pid_t pid) {
  return kill(pid, 0) == 0 || errno == EPERM;
}

// Removes what children killed outright (SIGKILL, a crash, a power cut)
// left in DIR: temporary outputs .FILE.aam-track-PID of this batch's
// files whose process is gone. Those of a run still going are kept.
void RemoveStaleTemporaries(const std::string& dir, const std::vector<Input>& inputs) {
  std::map<std::string, bool> ours;
  for (const Input& in : inputs) {
    ours[fs::path(in.json).filename().string()] = true;
    if (!in.video.empty()) ours[fs::path(in.video).filename().string()] = true;
  }
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    const size_t infix = name.rfind(kTempInfix);
    if (name.empty() || name[0] != '.' || infix == std::string::npos) continue;
    const std::string file = name.substr(1, infix - 1);
    const std::string pid_text = name.substr(infix + std::strlen(kTempInfix));
    if (ours.count(file) == 0 || pid_text.empty() || pid_text.size() > 9 ||
        pid_text.find_first_not_of("0123456789") != std::string::npos)
      continue;
    const pid_t pid = static_cast<pid_t>(std::stol(pid_text));
    if (ProcessAlive(pid)) continue;
    if (unlink(entry.path().c_str()) == 0)
      std::fprintf(stderr, "aam-track: removed '%s', the partial output of a run that was killed\n",
                   Shown(entry.path().string()).c_str());
  }
}

class Batch {
 public:
  explicit Batch(const BatchJob& job) : job_(job) {}
  int Run();

 private:
  void Prepare();
  void Launch(size_t index);
  void Relay(Child& child, const char* data, size_t n);
  void RelayLine(Child& child, const std::string& line);
  void Finish(Child& child, int status);
  void Report(size_t index, Outcome outcome, const std::string& detail);
  void HandleSignals();
  int Summary();

  const BatchJob& job_;
  std::vector<Input> inputs_;
  std::vector<Outcome> outcomes_;
  std::vector<std::string> reasons_;
  std::vector<Child> running_;
  size_t jobs_ = 1;
  size_t done_ = 0, failed_ = 0;
  unsigned long long frames_ = 0;
  int first_signal_ = 0;
  int signal_read_ = -1;
  Clock::time_point started_ = Clock::now();
};

// Everything that can be checked before a child runs: the inputs, their
// outputs (no two alike), DIR, the model. Throws.
void Batch::Prepare() {
  std::vector<std::string> paths = job_.inputs;
  for (const std::string& list : job_.lists) {
    const std::vector<std::string> more = ReadInputList(list);
    paths.insert(paths.end(), more.begin(), more.end());
  }
  if (paths.empty())
    throw UsageError(job_.lists.empty() ? "no INPUT given"
                                        : "no INPUT given: the --list files hold none");
  if (const std::string why = [&] {
        struct stat st;
        if (stat(job_.model.c_str(), &st) != 0)
          return std::string(errno == ENOENT ? "not found" : std::strerror(errno));
        return std::string(S_ISREG(st.st_mode) ? "" : S_ISDIR(st.st_mode) ? "is a directory"
                                                                         : "is not a regular file");
      }();
      !why.empty())
    throw aam::Error("model file '" + Shown(job_.model) + "' " + why);
  std::error_code ec;
  if (fs::exists(job_.out_dir, ec) && !fs::is_directory(job_.out_dir, ec))
    throw UsageError("--out-dir '" + Shown(job_.out_dir) + "' is not a directory");

  std::map<std::string, size_t> by_output;
  for (const std::string& path : paths) {
    if (path.find('\0') != std::string::npos)  // cannot be an argument
      throw UsageError("input '" + Shown(path.substr(0, path.find('\0'))) + "...' holds a NUL byte");
    const std::string name = job_.output_name(path);
    Input in;
    in.path = path;
    in.json = (fs::path(job_.out_dir) / (name + ".json")).string();
    if (!job_.video_kind.empty())
      in.video = (fs::path(job_.out_dir) / (name + "." + job_.video_kind)).string();
    const auto [it, fresh] = by_output.insert({in.json, inputs_.size()});
    if (!fresh) {
      const std::string& other = inputs_[it->second].path;
      if (other == path)
        throw UsageError("input '" + Shown(path) + "' is given twice");
      throw UsageError("inputs '" + Shown(other) + "' and '" + Shown(path) +
                       "' would both write '" + Shown(in.json) +
                       "' (the output is named after the input's file name): rename one, or "
                       "run them with different --out-dir");
    }
    inputs_.push_back(in);
  }
  // Created only for a batch that is going to run.
  fs::create_directories(job_.out_dir, ec);
  if (ec) throw aam::Error("cannot create --out-dir '" + Shown(job_.out_dir) + "': " + ec.message());
  if (access(job_.out_dir.c_str(), W_OK | X_OK) != 0)
    throw aam::Error("cannot write in --out-dir '" + Shown(job_.out_dir) + "': " +
                     std::strerror(errno));
  outcomes_.assign(inputs_.size(), Outcome::kNotRun);
  reasons_.assign(inputs_.size(), "");
  jobs_ = job_.jobs > 0 ? static_cast<size_t>(job_.jobs)
                        : static_cast<size_t>(std::max(1L, sysconf(_SC_NPROCESSORS_ONLN)));
  // Each running child holds two pipe ends here (four while it starts): more
  // jobs than the open-file limit allows would fail mid-batch.
  struct rlimit files {};
  if (getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur != RLIM_INFINITY) {
    const size_t fit = files.rlim_cur > 40 ? static_cast<size_t>((files.rlim_cur - 32) / 2) : 1;
    if (jobs_ > fit) {
      std::fprintf(stderr, "aam-track: --jobs %zu: %zu at a time, the most the open-file limit (%llu) allows\n",
                   jobs_, fit, static_cast<unsigned long long>(files.rlim_cur));
      jobs_ = fit;
    }
  }
  RemoveStaleTemporaries(job_.out_dir, inputs_);
}

void Batch::Launch(size_t index) {
  const Input& in = inputs_[index];
  // The child's argv, built before fork: after it only async-signal-safe
  // calls are made.
  std::vector<std::string> args = {job_.self, "--batch-child"};
  args.insert(args.end(), job_.child_args.begin(), job_.child_args.end());
  args.insert(args.end(), {"--model", job_.model, "--out", in.json});
  if (!in.video.empty()) args.insert(args.end(), {"--video", in.video});
  args.insert(args.end(), {"--", in.path});
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);

  int out_pipe[2], err_pipe[2];
  if (pipe2(out_pipe, O_CLOEXEC) != 0) throw aam::Error(std::string("pipe: ") + std::strerror(errno));
  if (pipe2(err_pipe, O_CLOEXEC) != 0) {
    close(out_pipe[0]);
    close(out_pipe[1]);
    throw aam::Error(std::string("pipe: ") + std::strerror(errno));
  }
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) {
    for (int fd : {out_pipe[0], out_pipe[1], err_pipe[0], err_pipe[1]}) close(fd);
    throw aam::Error(std::string("cannot start a child aam-track: ") + std::strerror(errno));
  }
  if (pid == 0) {
    // Its own process group: a Ctrl-C reaches the parent only, which
    // passes it on once (a second one would abort the child). It dies with
    // the parent (SIGTERM: it stops cleanly and removes its partial output).
    setpgid(0, 0);
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != parent) _exit(128 + SIGTERM);
    struct sigaction dfl = {};
    dfl.sa_handler = SIG_DFL;
    for (int s : {SIGINT, SIGTERM, SIGHUP}) sigaction(s, &dfl, nullptr);
    // Its stderr and stdout are pipes to the parent: when the parent is
    // gone, writing them must fail (EPIPE), not kill the child before it
    // removed its temporary outputs. (Ignored stays ignored across exec.)
    struct sigaction ign = {};
    ign.sa_handler = SIG_IGN;
    sigaction(SIGPIPE, &ign, nullptr);
    const int null_fd = open("/dev/null", O_RDONLY);
    if (null_fd >= 0) dup2(null_fd, STDIN_FILENO);
    dup2(out_pipe[1], STDOUT_FILENO);
    dup2(err_pipe[1], STDERR_FILENO);
    execv(argv[0], argv.data());
    const char* why = strerror(errno);
    const char prefix[] = "aam-track: error: cannot run aam-track: ";
    if (write(STDERR_FILENO, prefix, sizeof prefix - 1) < 0 ||
        write(STDERR_FILENO, why, std::strlen(why)) < 0 || write(STDERR_FILENO, "\n", 1) < 0) {
    }
    _exit(127);
  }
  close(out_pipe[1]);
  close(err_pipe[1]);
  Child child;
  child.index = index;
  child.pid = pid;
  child.out_fd = out_pipe[0];
  child.err_fd = err_pipe[0];
  child.started = Clock::now();
  running_.push_back(std::move(child));
}

// A child's stderr, line by line, labelled with its input: "aam-track:
// error: x" becomes "aam-track: INPUT: error: x".
void Batch::RelayLine(Child& child, const std::string& line) {
  static const std::string kTool = "aam-track: ";
  const std::string rest = line.rfind(kTool, 0) == 0 ? line.substr(kTool.size()) : line;
  if (child.first_error.empty() && rest.rfind("error: ", 0) == 0)
    child.first_error = rest.substr(std::strlen("error: "));
  const std::string labelled = kTool + Shown(inputs_[child.index].path) + ": " + rest + "\n";
  std::fputs(labelled.c_str(), stderr);
}

void Batch::Relay(Child& child, const char* data, size_t n) {
  child.err_partial.append(data, n);
  size_t start = 0;
  for (size_t nl; (nl = child.err_partial.find('\n', start)) != std::string::npos; start = nl + 1)
    RelayLine(child, child.err_partial.substr(start, nl - start));
  child.err_partial.erase(0, start);
}

std::string SignalName(int signum) {
  switch (signum) {
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    case SIGHUP: return "SIGHUP";
    case SIGKILL: return "SIGKILL";
    case SIGSEGV: return "SIGSEGV";
    case SIGABRT: return "SIGABRT";
    default: return "signal " + std::to_string(signum);
  }
}

void Batch::Report(size_t index, Outcome outcome, const std::string& detail) {
  outcomes_[index] = outcome;
  done_++;
  if (outcome == Outcome::kFailed || outcome == Outcome::kInterrupted) failed_++;
  const char* word = outcome == Outcome::kOk        ? "OK"
                     : outcome == Outcome::kSkipped ? "SKIPPED"
                     : outcome == Outcome::kFailed  ? "FAILED"
                                                    : "INTERRUPTED";
  std::fprintf(stderr, "aam-track: [%zu/%zu] %s %s: %s\n", done_, inputs_.size(), word,
               Shown(inputs_[index].path).c_str(), detail.c_str());
  std::fprintf(stderr, "aam-track: progress: %zu/%zu done, %zu failed, %zu running\n", done_,
               inputs_.size(), failed_, running_.size());
}

void Batch::Finish(Child& child, int status) {
  if (!child.err_partial.empty()) RelayLine(child, child.err_partial);
  const Input& in = inputs_[child.index];
  const double seconds = std::chrono::duration<double>(Clock::now() - child.started).count();
  unsigned long long frames = 0, found = 0, lost = 0;
  const size_t at = child.out_text.rfind(kStatusPrefix);
  if (at != std::string::npos)
    std::sscanf(child.out_text.c_str() + at + std::strlen(kStatusPrefix),
                "frames=%llu found=%llu lost=%llu", &frames, &found, &lost);
  char figures[200];
  std::snprintf(figures, sizeof figures, "%llu frames, %llu found, %llu lost, %.1f s", frames,
                found, lost, seconds);
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (code == 0 && IsRegular(in.json) && (in.video.empty() || IsRegular(in.video))) {
    frames_ += frames;
    Report(child.index, Outcome::kOk, std::string(figures) + " -> " + Shown(in.json));
    return;
  }
  std::string why;
  Outcome outcome = Outcome::kFailed;
  const int signum = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
  if (first_signal_ != 0 && (signum == SIGINT || signum == SIGTERM || signum == SIGHUP)) {
    // The signal passed on reached it before its handlers were set up:
    // it had created nothing yet.
    why = "stopped by " + SignalName(signum) + " as it started";
    outcome = Outcome::kInterrupted;
  } else if (signum != 0) {
    why = "killed by " + SignalName(signum);
  } else if (code == 128 + SIGINT || code == 128 + SIGTERM || code == 128 + SIGHUP) {
    why = "stopped by " + SignalName(code - 128) + "; its output was not kept";
    outcome = Outcome::kInterrupted;
  } else if (code == 0) {
    why = "ended without its output '" + Shown(in.json) + "'";
  } else if (!child.first_error.empty()) {
    why = child.first_error;
  } else {
    why = "exit status " + std::to_string(code);
  }
  reasons_[child.index] = why;
  Report(child.index, outcome, why + " (" + figures + ")");
}

// The first signal stops new launches and is passed on to the running
// children (they drain and stop cleanly); later ones are passed on too
// (the children abort).
void Batch::HandleSignals() {
  unsigned char bytes[64];
  ssize_t n;
  while ((n = read(signal_read_, bytes, sizeof bytes)) > 0) {
    for (ssize_t i = 0; i < n; i++) {
      const int signum = bytes[i];
      if (first_signal_ == 0) {
        first_signal_ = signum;
        std::fprintf(stderr,
                     "aam-track: %s: no more inputs started; %zu running finish cleanly (signal "
                     "again to abort them)\n",
                     SignalName(signum).c_str(), running_.size());
      } else {
        std::fprintf(stderr, "aam-track: %s again: aborting the running inputs\n",
                     SignalName(signum).c_str());
      }
      for (const Child& c : running_) kill(c.pid, signum);
    }
  }
}

int Batch::Summary() {
  size_t ok = 0, skipped = 0, failed = 0, interrupted = 0, not_run = 0;
  for (Outcome o : outcomes_) {
    ok += o == Outcome::kOk;
    skipped += o == Outcome::kSkipped;
    failed += o == Outcome::kFailed;
    interrupted += o == Outcome::kInterrupted;
    not_run += o == Outcome::kNotRun;
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - started_).count();
  std::fprintf(stderr,
               "aam-track: summary: %zu inputs: %zu OK, %zu skipped (complete), %zu FAILED, %zu "
               "interrupted, %zu not run; %llu frames in %.1f s\n",
               inputs_.size(), ok, skipped, failed, interrupted, not_run, frames_, seconds);
  for (size_t i = 0; i < inputs_.size(); i++)
    if (outcomes_[i] == Outcome::kFailed)
      std::fprintf(stderr, "aam-track: FAILED: %s: %s\n", Shown(inputs_[i].path).c_str(),
                   reasons_[i].c_str());
  if (first_signal_ != 0) return 128 + first_signal_;
  return failed + interrupted > 0 ? 1 : 0;
}

int Batch::Run() {
  Prepare();
  int fds[2];
  if (pipe2(fds, O_CLOEXEC | O_NONBLOCK) != 0)
    throw aam::Error(std::string("pipe: ") + std::strerror(errno));
  signal_read_ = fds[0];
  g_signal_pipe = fds[1];
  struct sigaction sa = {};
  sa.sa_handler = OnSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  for (int s : {SIGINT, SIGTERM, SIGHUP}) sigaction(s, &sa, nullptr);
  struct sigaction ign = {};
  ign.sa_handler = SIG_IGN;
  sigaction(SIGPIPE, &ign, nullptr);  // a closed stderr must not kill the batch

  size_t next = 0;
  for (;;) {
    while (first_signal_ == 0 && running_.size() < jobs_ && next < inputs_.size()) {
      const size_t index = next++;
      const Input& in = inputs_[index];
      if (job_.resume && IsRegular(in.json) && (in.video.empty() || IsRegular(in.video))) {
        Report(index, Outcome::kSkipped, "complete output '" + Shown(in.json) + "' exists");
        continue;
      }
      try {
        Launch(index);
      } catch (const aam::Error& e) {
        // Out of processes or file descriptors: wait for a running child
        // to end and retry with fewer at a time; with none running, this
        // input fails and the batch goes on.
        if (!running_.empty()) {
          --next;
          jobs_ = running_.size();
          std::fprintf(stderr, "aam-track: %s; %zu at a time from now on\n", e.what(), jobs_);
          break;
        }
        Report(index, Outcome::kFailed, e.what());
      }
    }
    if (running_.empty()) break;
    std::vector<pollfd> polls = {{signal_read_, POLLIN, 0}};
    for (const Child& c : running_) {
      if (c.out_fd >= 0) polls.push_back({c.out_fd, POLLIN, 0});
      if (c.err_fd >= 0) polls.push_back({c.err_fd, POLLIN, 0});
    }
    if (poll(polls.data(), polls.size(), -1) < 0 && errno != EINTR)
      throw aam::Error(std::string("poll: ") + std::strerror(errno));
    HandleSignals();
    for (size_t k = 0; k < running_.size();) {
      Child& c = running_[k];
      char buf[4096];
      for (int* fd : {&c.out_fd, &c.err_fd}) {
        if (*fd < 0) continue;
        pollfd p = {*fd, POLLIN, 0};
        if (poll(&p, 1, 0) <= 0) continue;
        const ssize_t n = read(*fd, buf, sizeof buf);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
          close(*fd);
          *fd = -1;
        } else if (fd == &c.out_fd) {
          c.out_text.append(buf, static_cast<size_t>(n));
        } else {
          Relay(c, buf, static_cast<size_t>(n));
        }
      }
      if (c.out_fd < 0 && c.err_fd < 0) {
        int status = 0;
        while (waitpid(c.pid, &status, 0) < 0 && errno == EINTR) {
        }
        Child finished = std::move(c);
        running_.erase(running_.begin() + static_cast<std::ptrdiff_t>(k));
        Finish(finished, status);
      } else {
        k++;
      }
    }
  }
  return Summary();
}

}  // namespace

std::vector<std::string> ReadInputList(const std::string& path) {
  std::ifstream file;
  std::istream* in = &std::cin;
  if (path != "-") {
    struct stat st;
    if (stat(path.c_str(), &st) != 0)
      throw aam::Error("--list '" + Shown(path) + "': " + std::strerror(errno));
    if (S_ISDIR(st.st_mode)) throw aam::Error("--list '" + Shown(path) + "' is a directory");
    file.open(path);
    if (!file) throw aam::Error("--list '" + Shown(path) + "': cannot read it");
    in = &file;
  }
  std::vector<std::string> inputs;
  std::string line;
  for (int number = 1; std::getline(*in, line); number++) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const size_t first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    if (line.find('\0') != std::string::npos)
      throw aam::Error("--list '" + Shown(path) + "', line " + std::to_string(number) +
                       ": holds a NUL byte");
    inputs.push_back(line);
  }
  if (in->bad()) throw aam::Error("--list '" + Shown(path) + "': read error");
  return inputs;
}

int RunBatch(const BatchJob& job) { return Batch(job).Run(); }

}  // namespace aam::track
