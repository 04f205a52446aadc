// aam-track's batch mode (several inputs, --list, --out-dir, --jobs,
// --resume) and the tracker options it shares with single runs
// (--max-objects, --quality, --temporal-filter, ...). Runs the built binary
// (env AAM_TRACK) on short synthetic image sequences.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "aam/annotation_io.h"
#include "aam/model_builder.h"
#include "gst_test_util.h"
#include "json_reader.h"
#include "test_util.h"

namespace aam::gsttest {
namespace {

namespace fs = std::filesystem;

constexpr int kSourceFrames = 30;  // the synthetic sequence on disk
constexpr int kClipFrames = 6;     // frames of each batch input
constexpr int kBatchInputs = 20;

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

int CountOccurrences(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) n++;
  return n;
}

int CountLines(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) n++;
  return n;
}

// Temporary outputs (.NAME.aam-track-PID) left in `dir`.
std::vector<std::string> Temporaries(const std::string& dir) {
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().find(".aam-track-") != std::string::npos)
      found.push_back(e.path().string());
  return found;
}

class AamTrackBatch : public ::testing::Test {
 protected:
  void SetUp() override {
    if (AamTrackPath().empty()) GTEST_SKIP() << "AAM_TRACK is not set (run via meson test)";
    dir_ = aam::test::TempDir();
    synth::CassetteOptions options;
    options.frames = kSourceFrames;
    synth::WriteCassetteDataset(dir_ + "/synth", options);
    model_ = CassetteModelPath();
  }

  // dir_/in/NAME/%05d.png: `frames` symlinks to the synthetic frames from
  // `offset` on. Its output name is NAME.
  std::string Clip(const std::string& name, int offset, int frames = kClipFrames) {
    const std::string d = dir_ + "/in/" + name;
    fs::create_directories(d);
    for (int i = 0; i < frames; i++) {
      char from[32], to[32];
      std::snprintf(from, sizeof from, "frame_%05d.png", (offset + i) % kSourceFrames);
      std::snprintf(to, sizeof to, "/%05d.png", i);
      fs::create_symlink(dir_ + "/synth/sequence/" + from, d + to);
    }
    return d + "/%05d.png";
  }
  std::vector<std::string> Clips(int n, int frames = kClipFrames) {
    std::vector<std::string> patterns;
    for (int k = 0; k < n; k++)
      patterns.push_back(Clip("clip_" + std::to_string(k), k % 7, frames));
    return patterns;
  }
  // Runs aam-track; stderr to dir_/stderr.txt.
  int Run(const std::string& args) {
    return RunCommand(Quote(AamTrackPath()) + " --model " + Quote(model_) + " " + args + " 2> " +
                      Quote(dir_ + "/stderr.txt"));
  }
  std::string Stderr() { return ReadText(dir_ + "/stderr.txt"); }
  // The single-input run's output for `pattern` (with `options`).
  std::string Serial(const std::string& pattern, const std::string& options = "") {
    const std::string out = dir_ + "/serial.json";
    EXPECT_EQ(Run(options + " --out " + Quote(out) + " " + Quote(pattern)), 0) << Stderr();
    return ReadText(out);
  }
  std::string ListFile(const std::vector<std::string>& inputs) {
    std::string text = "# batch inputs\n\n";
    for (const std::string& in : inputs) text += in + "\n";
    const std::string path = dir_ + "/inputs.txt";
    WriteText(path, text);
    return path;
  }
  pid_t Spawn(const std::vector<std::string>& args) {
    const std::string err = dir_ + "/stderr.txt";
    const std::string tool = AamTrackPath();
    const pid_t pid = fork();
    if (pid == 0) {
      const int fd = open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(fd, 2);
      std::vector<char*> argv = {const_cast<char*>(tool.c_str()), const_cast<char*>("--model"),
                                 const_cast<char*>(model_.c_str())};
      for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(tool.c_str(), argv.data());
      _exit(127);
    }
    return pid;
  }
  static int JsonFiles(const std::string& dir) {
    int n = 0;
    for (const auto& e : fs::directory_iterator(dir))
      n += e.path().extension() == ".json" && e.path().filename().string()[0] != '.';
    return n;
  }

  std::string dir_, model_;
};

TEST_F(AamTrackBatch, TwentyInputsWithTwoJobsEqualSerialRuns) {
  const std::vector<std::string> clips = Clips(kBatchInputs);
  std::vector<std::string> serial;
  const auto t0 = std::chrono::steady_clock::now();
  for (const std::string& c : clips) serial.push_back(Serial(c));
  const auto t1 = std::chrono::steady_clock::now();
  const std::string out = dir_ + "/out";
  ASSERT_EQ(Run("--jobs 2 --out-dir " + Quote(out) + " --list " + Quote(ListFile(clips))), 0)
      << Stderr();
  const auto t2 = std::chrono::steady_clock::now();
  std::printf("serial %.1f s, --jobs 2 %.1f s\n",
              std::chrono::duration<double>(t1 - t0).count(),
              std::chrono::duration<double>(t2 - t1).count());
  const std::string err = Stderr();
  for (int k = 0; k < kBatchInputs; k++) {
    const std::string json = out + "/clip_" + std::to_string(k) + ".json";
    EXPECT_EQ(ReadText(json), serial[k]) << json;
    EXPECT_EQ(CountLines(json), kClipFrames);
    EXPECT_NE(err.find("OK " + clips[k] + ": " + std::to_string(kClipFrames) + " frames, 1 found, 0 lost"),
              std::string::npos)
        << err;
  }
  EXPECT_EQ(CountOccurrences(err, "] OK "), kBatchInputs) << err;
  EXPECT_NE(err.find("progress: 20/20 done, 0 failed"), std::string::npos) << err;
  EXPECT_NE(err.find("summary: 20 inputs: 20 OK, 0 skipped (complete), 0 FAILED"), std::string::npos)
      << err;
  EXPECT_TRUE(Temporaries(out).empty());
  // Positional inputs do the same (and a single input with --out-dir is a
  // batch of one), with the element options passed on to every input.
  const std::string tf_serial = Serial(clips[3], "--no-temporal-filter --quality 1.5");
  ASSERT_EQ(Run("--no-temporal-filter --quality 1.5 --out-dir " + Quote(dir_ + "/one") + " " +
                Quote(clips[3])),
            0)
      << Stderr();
  EXPECT_EQ(ReadText(dir_ + "/one/clip_3.json"), tf_serial);
}

TEST_F(AamTrackBatch, ResumeAfterSigkillRedoesOnlyTheUnfinishedInputs) {
  // Longer inputs so the kill lands mid-batch.
  const std::vector<std::string> clips = Clips(kBatchInputs, 12);
  const std::string out = dir_ + "/out";
  const std::string list = ListFile(clips);
  const pid_t pid = Spawn({"--jobs", "2", "--out-dir", out, "--list", list});
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while ((!fs::exists(out) || JsonFiles(out) < 4) && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  // Children mid-run, with temporary outputs.
  while (Temporaries(out).empty() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  ASSERT_FALSE(Temporaries(out).empty());
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  // The children die with it (SIGTERM: they stop and remove their
  // temporary outputs); wait for that.
  const auto gone = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (!Temporaries(out).empty() && std::chrono::steady_clock::now() < gone)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_TRUE(Temporaries(out).empty());
  // A partial output of a child killed outright (as by a power cut): a
  // temporary name with a process that no longer exists.
  WriteText(out + "/.clip_19.json.aam-track-4194000", "{\"frame\": 0");

  std::vector<std::string> serial;
  for (const std::string& c : clips) serial.push_back(Serial(c));
  std::map<int, std::pair<ino_t, time_t>> kept;  // complete before the resume
  for (int k = 0; k < kBatchInputs; k++) {
    struct stat st;
    const std::string json = out + "/clip_" + std::to_string(k) + ".json";
    if (stat(json.c_str(), &st) != 0) continue;
    EXPECT_EQ(ReadText(json), serial[k]) << json << " is there but not complete";
    kept[k] = {st.st_ino, st.st_mtime};
  }
  ASSERT_GE(kept.size(), 4u);
  ASSERT_LT(kept.size(), static_cast<size_t>(kBatchInputs)) << "the batch ended before the kill";

  std::this_thread::sleep_for(std::chrono::milliseconds(1100));  // mtimes would change
  ASSERT_EQ(Run("--resume --jobs 2 --out-dir " + Quote(out) + " --list " + Quote(list)), 0)
      << Stderr();
  const std::string err = Stderr();
  EXPECT_NE(err.find("removed '" + out + "/.clip_19.json.aam-track-4194000'"), std::string::npos)
      << err;
  for (int k = 0; k < kBatchInputs; k++) {
    const std::string json = out + "/clip_" + std::to_string(k) + ".json";
    EXPECT_EQ(ReadText(json), serial[k]) << json;
    const bool skipped = err.find("SKIPPED " + clips[k] + ":") != std::string::npos;
    const bool redone = err.find("OK " + clips[k] + ":") != std::string::npos;
    EXPECT_EQ(skipped, kept.count(k) == 1) << k << "\n" << err;
    EXPECT_EQ(redone, kept.count(k) == 0) << k << "\n" << err;
    if (kept.count(k) == 1) {
      struct stat st;
      ASSERT_EQ(stat(json.c_str(), &st), 0);
      EXPECT_EQ(st.st_ino, kept[k].first) << json << " was rewritten";
      EXPECT_EQ(st.st_mtime, kept[k].second) << json << " was rewritten";
    }
  }
  EXPECT_NE(err.find(std::to_string(kBatchInputs - kept.size()) + " OK, " +
                     std::to_string(kept.size()) + " skipped (complete)"),
            std::string::npos)
      << err;
  EXPECT_TRUE(Temporaries(out).empty());
}

TEST_F(AamTrackBatch, SigtermStopsLaunchingAndKeepsNoPartialOutput) {
  // Inputs of 60 frames (the 30 twice): long enough to be interrupted.
  const std::vector<std::string> clips = Clips(10, 60);
  const std::string out = dir_ + "/out";
  const pid_t pid = Spawn({"--jobs", "2", "--out-dir", out, "--list", ListFile(clips)});
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while ((!fs::exists(out) || JsonFiles(out) < 1) && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  // Both slots busy again: running children get the signal.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 143) << Stderr();
  const std::string err = Stderr();
  EXPECT_NE(err.find("SIGTERM: no more inputs started"), std::string::npos) << err;
  EXPECT_NE(err.find("not run;"), std::string::npos) << err;
  EXPECT_GE(CountOccurrences(err, "INTERRUPTED"), 1) << err;
  EXPECT_TRUE(Temporaries(out).empty());
  const int done = JsonFiles(out);
  EXPECT_LT(done, 10) << err;
  // What is there is complete; a resume finishes the rest.
  for (int k = 0; k < 10; k++) {
    const std::string json = out + "/clip_" + std::to_string(k) + ".json";
    if (fs::exists(json)) {
      EXPECT_EQ(CountLines(json), 60) << json;
    }
  }
  ASSERT_EQ(Run("--resume --jobs 2 --out-dir " + Quote(out) + " --list " +
                Quote(dir_ + "/inputs.txt")),
            0)
      << Stderr();
  EXPECT_EQ(CountOccurrences(Stderr(), "SKIPPED"), done);
  for (int k = 0; k < 10; k++)
    EXPECT_EQ(CountLines(out + "/clip_" + std::to_string(k) + ".json"), 60);
}

TEST_F(AamTrackBatch, AFailingInputIsNamedAndTheOthersComplete) {
  const std::vector<std::string> clips = Clips(2);
  const std::string missing = dir_ + "/in/missing.mp4";
  const std::string corrupt = dir_ + "/in/corrupt.mp4";
  WriteText(corrupt, std::string(4096, 'x'));
  const std::string out = dir_ + "/out";
  fs::create_directories(out);
  WriteText(out + "/corrupt.json", "older output\n");  // kept by a failed run
  ASSERT_EQ(Run("--out-dir " + Quote(out) + " " + Quote(clips[0]) + " " + Quote(missing) + " " +
                Quote(corrupt) + " " + Quote(clips[1])),
            1);
  const std::string err = Stderr();
  EXPECT_NE(err.find("FAILED " + missing + ": input file '" + missing + "' not found"),
            std::string::npos)
      << err;
  EXPECT_NE(err.find("FAILED " + corrupt + ": "), std::string::npos) << err;
  EXPECT_NE(err.find("summary: 4 inputs: 2 OK, 0 skipped (complete), 2 FAILED"), std::string::npos)
      << err;
  EXPECT_NE(err.find("aam-track: FAILED: " + missing), std::string::npos) << err;
  EXPECT_EQ(ReadText(out + "/clip_0.json"), Serial(clips[0]));
  EXPECT_EQ(ReadText(out + "/clip_1.json"), Serial(clips[1]));
  EXPECT_FALSE(fs::exists(out + "/missing.json"));
  EXPECT_EQ(ReadText(out + "/corrupt.json"), "older output\n");
  EXPECT_TRUE(Temporaries(out).empty());
}

// More --jobs than the open-file limit allows (two pipes per child): the
// batch runs as many as fit and every input completes (it once ended with
// "pipe: Too many open files" and no summary; found by an adversarial test).
TEST_F(AamTrackBatch, JobsBeyondTheOpenFileLimitAreCappedNotFatal) {
  const std::vector<std::string> clips = Clips(24, 2);
  const std::string out = dir_ + "/out";
  ASSERT_EQ(RunCommand("ulimit -n 64 && " + Quote(AamTrackPath()) + " --model " + Quote(model_) +
                       " --jobs 1024 --out-dir " + Quote(out) + " --list " + Quote(ListFile(clips)) +
                       " 2> " + Quote(dir_ + "/stderr.txt")),
            0)
      << Stderr();
  EXPECT_NE(Stderr().find("--jobs 1024: 16 at a time"), std::string::npos) << Stderr();
  EXPECT_NE(Stderr().find("summary: 24 inputs: 24 OK"), std::string::npos) << Stderr();
  EXPECT_EQ(JsonFiles(out), 24);
}

TEST_F(AamTrackBatch, CollisionsAndBadBatchArgumentsAreRefused) {
  const std::string a = Clip("same", 0);
  fs::create_directories(dir_ + "/other");
  const std::string x1 = dir_ + "/in/x.mp4", x2 = dir_ + "/other/x.mkv";
  WriteText(x1, "");
  WriteText(x2, "");
  const std::string out = Quote(dir_ + "/out");
  struct Case {
    std::string args, message;
  };
  const std::vector<Case> cases = {
      {"--out-dir " + out + " " + Quote(x1) + " " + Quote(x2),
       "inputs '" + x1 + "' and '" + x2 + "' would both write '" + dir_ + "/out/x.json'"},
      {"--out-dir " + out + " " + Quote(a) + " " + Quote(a), "input '" + a + "' is given twice"},
      {Quote(x1) + " " + Quote(a), "several inputs (or --list) need --out-dir DIR"},
      {"--out-dir " + out + " --out f.json " + Quote(a), "--out names one output"},
      {"--out-dir " + out + " --video avi " + Quote(a), "--video is the kind of video"},
      {"--resume --out f.json " + Quote(a), "--resume needs --out-dir DIR"},
      {"--jobs 2 --out f.json " + Quote(a), "--jobs needs --out-dir DIR"},
      {"--out-dir " + out + " --jobs -1 " + Quote(a), "--jobs"},
      {"--out-dir " + out + " --jobs 5000 " + Quote(a), "out of range"},
      {"--out-dir " + out + " --list " + Quote(dir_ + "/nolist.txt"), "--list '" + dir_ + "/nolist.txt'"},
      {"--out-dir " + out + " --list /dev/null", "the --list files hold none"},
      {"--out-dir " + Quote(x1) + " " + Quote(a), "--out-dir '" + x1 + "' is not a directory"},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(Run(c.args), 1) << c.args;
    EXPECT_NE(Stderr().find(c.message), std::string::npos) << c.args << "\n" << Stderr();
  }
  EXPECT_FALSE(fs::exists(dir_ + "/out")) << "a refused batch created its directory";
  EXPECT_FALSE(fs::exists("f.json"));
  // The list: comments, blank lines, CRLF; '-' is stdin.
  const std::string b = Clip("b", 3);
  WriteText(dir_ + "/crlf.txt", "# two\r\n\r\n  # indented comment\r\n" + a + "\r\n" + b + "\r\n");
  ASSERT_EQ(RunCommand(Quote(AamTrackPath()) + " --model " + Quote(model_) + " --out-dir " + out +
                       " --list - < " + Quote(dir_ + "/crlf.txt") + " 2> " +
                       Quote(dir_ + "/stderr.txt")),
            0)
      << Stderr();
  EXPECT_EQ(JsonFiles(dir_ + "/out"), 2);
  EXPECT_TRUE(fs::exists(dir_ + "/out/same.json"));
  EXPECT_TRUE(fs::exists(dir_ + "/out/b.json"));
}

TEST_F(AamTrackBatch, VideoBesideEachOutputAndResumeNeedsBoth) {
  const std::vector<std::string> clips = Clips(2);
  const std::string out = dir_ + "/out";
  ASSERT_EQ(Run("--video mp4 --out-dir " + Quote(out) + " " + Quote(clips[0]) + " " +
                Quote(clips[1])),
            0)
      << Stderr();
  for (int k = 0; k < 2; k++) {
    const std::string name = out + "/clip_" + std::to_string(k);
    EXPECT_EQ(ReadText(name + ".json"), Serial(clips[k]));
    EXPECT_EQ(DecodedFrames(name + ".mp4"), kClipFrames) << name;
  }
  // An input whose video is missing is not complete: --resume redoes it.
  fs::remove(out + "/clip_1.mp4");
  ASSERT_EQ(Run("--resume --video mp4 --out-dir " + Quote(out) + " " + Quote(clips[0]) + " " +
                Quote(clips[1])),
            0)
      << Stderr();
  EXPECT_NE(Stderr().find("SKIPPED " + clips[0] + ":"), std::string::npos) << Stderr();
  EXPECT_NE(Stderr().find("OK " + clips[1] + ":"), std::string::npos) << Stderr();
  EXPECT_EQ(DecodedFrames(out + "/clip_1.mp4"), kClipFrames);
  EXPECT_TRUE(Temporaries(out).empty());
}

// The object ids and states of every frame of a JSON lines file.
std::vector<std::vector<std::pair<int, std::string>>> States(const std::string& path) {
  std::vector<std::vector<std::pair<int, std::string>>> frames;
  for (const Json& line : ReadJsonLines(path)) {
    frames.emplace_back();
    for (const Json& o : line.at("objects").arr())
      frames.back().push_back({static_cast<int>(o.at("id").num()), o.at("state").str()});
  }
  return frames;
}

TEST_F(AamTrackBatch, TrackerOptionsChangeWhatIsTracked) {
  const std::string pattern = dir_ + "/synth/sequence/frame_%05d.png";
  const std::string base = Serial(pattern);
  const std::string out = dir_ + "/opt.json";
  auto run = [&](const std::string& options) {
    EXPECT_EQ(Run(options + " --out " + Quote(out) + " " + Quote(pattern)), 0) << options << Stderr();
    return ReadText(out);
  };
  {  // Default: one object, tracked.
    int tracking = 0;
    for (const auto& f : States(dir_ + "/serial.json")) {
      EXPECT_LE(f.size(), 1u);
      for (const auto& o : f) tracking += o.second == "tracking";
    }
    EXPECT_GT(tracking, kSourceFrames / 2);
  }
  // --no-temporal-filter and --no-robust change the fits (--robust and
  // --temporal-filter are the defaults, so they do not).
  EXPECT_NE(run("--no-temporal-filter"), base);
  EXPECT_NE(run("--no-robust"), base);
  EXPECT_EQ(run("--robust"), base);
  EXPECT_EQ(run("--temporal-filter"), base);
  // The strictest --quality rejects every fit: nothing is ever tracked.
  run("--quality 0.01");
  for (const auto& f : States(out))
    for (const auto& o : f) EXPECT_NE(o.second, "tracking");
  // One search configuration per frame: the search cannot finish in 30
  // frames, so nothing is found.
  run("--max-search-configurations 1");
  for (const auto& f : States(out)) EXPECT_TRUE(f.empty());
  // --init none starts from the mean shape: other fits than the search's.
  EXPECT_NE(run("--init none"), base);

  // Two cassettes side by side: --max-objects 2 (searching for more every
  // frame) tracks both, the default one.
  const std::string two = dir_ + "/two";
  fs::create_directories(two);
  for (int i = 0; i < 12; i++) {
    char a[256], b[256], c[256];
    std::snprintf(a, sizeof a, "%s/synth/sequence/frame_%05d.png", dir_.c_str(), i);
    std::snprintf(b, sizeof b, "%s/synth/sequence/frame_%05d.png", dir_.c_str(), i + 10);
    std::snprintf(c, sizeof c, "%s/%05d.png", two.c_str(), i);
    cv::Mat both;
    cv::hconcat(cv::imread(a, cv::IMREAD_UNCHANGED), cv::imread(b, cv::IMREAD_UNCHANGED), both);
    cv::imwrite(c, both);
  }
  const std::string two_pattern = two + "/%05d.png";
  EXPECT_EQ(Run("--max-objects 2 --redetect-interval 1 --out " + Quote(out) + " " +
                Quote(two_pattern)),
            0)
      << Stderr();
  int frames_with_two = 0;
  std::set<int> ids;
  for (const auto& f : States(out)) {
    EXPECT_LE(f.size(), 2u);
    for (const auto& o : f) ids.insert(o.first);
    frames_with_two += f.size() == 2;
  }
  EXPECT_GE(ids.size(), 2u);
  EXPECT_GT(frames_with_two, 6);
  EXPECT_EQ(Run("--out " + Quote(out) + " " + Quote(two_pattern)), 0) << Stderr();
  for (const auto& f : States(out)) EXPECT_LE(f.size(), 1u);
}

TEST_F(AamTrackBatch, TrackerOptionValuesAreChecked) {
  const std::string pattern = dir_ + "/synth/sequence/frame_%05d.png";
  const std::string out = Quote(dir_ + "/x.json");
  struct Case {
    std::string args, message;
  };
  const std::vector<Case> cases = {
      {"--quality abc", "--quality: 'abc' is not a number"},
      {"--quality 1000", "--quality: 1000 is out of range"},
      {"--quality nan", "--quality: 'nan' is not a number"},
      {"--max-objects 0", "--max-objects: 0 is out of range"},
      {"--redetect-interval -1", "--redetect-interval: -1 is out of range"},
      {"--max-search-configurations x", "--max-search-configurations: 'x' is not an integer"},
      {"--init sideways", "--init must be auto|roi|none, not 'sideways'"},
      {"--init roi", "--init roi searches only inside the boxes of an upstream detector"},
      {"--detector yolo", "--detector must be facedetect, not 'yolo'"},
      // A flag: "yes" is a second INPUT.
      {"--robust yes", "several inputs (or --list) need --out-dir DIR"},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(Run(c.args + " --out " + out + " " + Quote(pattern)), 1) << c.args;
    EXPECT_NE(Stderr().find(c.message), std::string::npos) << c.args << "\n" << Stderr();
  }
  EXPECT_FALSE(fs::exists(dir_ + "/x.json"));
}

TEST_F(AamTrackBatch, FaceDetectorFeedsInitRoi) {
  if (RunCommand("gst-inspect-1.0 facedetect > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "facedetect is not installed (gstreamer1.0-opencv)";
  const std::string pattern = dir_ + "/synth/sequence/frame_%05d.png";
  const std::string base = Serial(pattern);
  const std::string out = dir_ + "/roi.json";
  // The detector passes the frames on unchanged: with --init auto the fits
  // are the same as without it.
  ASSERT_EQ(Run("--detector facedetect --out " + Quote(out) + " " + Quote(pattern)), 0) << Stderr();
  EXPECT_EQ(ReadText(out), base);
  EXPECT_EQ(Stderr().find("ERROR"), std::string::npos) << Stderr();
  // A cassette is no face: with --init roi no box, so nothing starts,
  // though the whole-frame search finds it in every run above.
  ASSERT_EQ(Run("--init roi --detector facedetect --out " + Quote(out) + " " + Quote(pattern)), 0)
      << Stderr();
  const auto lines = ReadJsonLines(out);
  EXPECT_EQ(static_cast<int>(lines.size()), kSourceFrames);
  for (const Json& l : lines) EXPECT_TRUE(l.at("objects").arr().empty());
}

// A real face: facedetect's box starts the track with --init roi, and the
// fits follow the annotated landmarks.
TEST_F(AamTrackBatch, InitRoiTracksARealFaceFromFacedetectsBox) {
  AAM_REQUIRE_DATA("talking_face");
  const std::string data = aam::test::DataDir() + "/talking_face";
  if (!fs::is_directory(data + "/images"))
    GTEST_SKIP() << data << "/images is absent: real-data test skipped";
  if (RunCommand("gst-inspect-1.0 facedetect > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "facedetect is not installed (gstreamer1.0-opencv)";
  TrainingSet training;
  for (int i = 0; i < 100; i += 10) {
    char image[64], points[64];
    std::snprintf(image, sizeof image, "/images/franck_%05d.jpg", i);
    std::snprintf(points, sizeof points, "/points/franck_%05d.pts", i);
    training.samples.push_back({data + image, cv::imread(data + image, cv::IMREAD_GRAYSCALE),
                                ReadPts(data + points).points});
  }
  model_ = dir_ + "/franck.aam";
  BuildModel(training, BuildOptions{}).Save(model_);
  const std::string out = dir_ + "/roi.json";
  // 20 frames: the first 20 files of the sequence, through a clip of links.
  const std::string clip = dir_ + "/face";
  fs::create_directories(clip);
  constexpr int kFrames = 20;
  for (int i = 0; i < kFrames; i++) {
    char from[64], to[32];
    std::snprintf(from, sizeof from, "/images/franck_%05d.jpg", i);
    std::snprintf(to, sizeof to, "/%05d.jpg", i);
    fs::create_symlink(data + from, clip + to);
  }
  ASSERT_EQ(Run("--init roi --detector facedetect --out " + Quote(out) + " " +
                Quote(clip + "/%05d.jpg")),
            0)
      << Stderr();
  const std::vector<Json> lines = ReadJsonLines(out);
  ASSERT_EQ(static_cast<int>(lines.size()), kFrames);
  int fitted = 0;
  double error = 0;
  for (int i = 0; i < kFrames; i++) {
    for (const Json& o : lines[i].at("objects").arr()) {
      if (o.at("state").str() == "lost") continue;
      char points[64];
      std::snprintf(points, sizeof points, "/points/franck_%05d.pts", i);
      const Shape truth = ReadPts(data + points).points;
      const std::vector<Json>& p = o.at("points").arr();
      ASSERT_EQ(static_cast<Eigen::Index>(p.size()), truth.cols());
      double e = 0;
      for (size_t k = 0; k < p.size(); k++)
        e += std::hypot(p[k].arr()[0].num() - truth(0, static_cast<Eigen::Index>(k)),
                        p[k].arr()[1].num() - truth(1, static_cast<Eigen::Index>(k)));
      error += e / static_cast<double>(p.size());
      fitted++;
    }
  }
  EXPECT_GE(fitted, kFrames / 2) << "few frames with a face";
  if (fitted > 0) {
    EXPECT_LT(error / fitted, 10.0) << "mean landmark error, px";
  }
  std::printf("init roi: %d of %d frames fitted, mean landmark error %.2f px\n", fitted, kFrames,
              fitted > 0 ? error / fitted : 0.0);
}

}  // namespace
}  // namespace aam::gsttest
