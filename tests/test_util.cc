#include "test_util.h"

#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>

#include <unistd.h>

#include <gtest/gtest.h>

namespace aam::test {

namespace fs = std::filesystem;

std::string DataDir() {
  // meson sets AAM_DATA_DIR; a hand-run binary falls back on the source tree.
  fs::path dir;
  if (const char* env = std::getenv("AAM_DATA_DIR"); env && *env) {
    dir = env;
  } else if (const char* src = std::getenv("AAM_SOURCE_DIR"); src && *src) {
    dir = fs::path(src) / ".." / "shared" / "data";
  } else {
    return "";
  }
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return "";
  fs::path canonical = fs::weakly_canonical(dir, ec);
  return (ec ? dir : canonical).string();
}

std::string TempDir() {
  static std::mutex mutex;
  static std::map<std::string, std::string> made;  // test name -> directory
  const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "no_test";
  std::lock_guard<std::mutex> lock(mutex);
  auto it = made.find(name);
  if (it != made.end()) return it->second;
  std::string safe = name;
  for (char& c : safe)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '_') c = '_';
  fs::path dir = fs::path(::testing::TempDir()) /
                 ("aam_test_" + std::to_string(::getpid()) + "_" + safe);
  fs::remove_all(dir);
  fs::create_directories(dir);
  made[name] = dir.string();
  return dir.string();
}

Shape SquareWithInnerSquare() {
  return (Shape(2, 8) << 0, 10, 10, 0, 3, 7.2, 6.9, 3.1,   // x
          0, 0, 10, 10, 3.1, 2.9, 7, 6.8)                  // y
      .finished();
}

std::vector<LandmarkInfo> TwoClosedPaths(int inner_flags) {
  std::vector<LandmarkInfo> t(8);
  for (int i = 0; i < 4; ++i) t[static_cast<size_t>(i)] = {0, 0, (i + 3) % 4, (i + 1) % 4};
  for (int i = 0; i < 4; ++i) t[static_cast<size_t>(4 + i)] = {1, inner_flags, 4 + (i + 3) % 4, 4 + (i + 1) % 4};
  return t;
}

}  // namespace aam::test
