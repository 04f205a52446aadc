// Shared helpers for the test suite.
#pragma once

#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "aam/annotation_io.h"
#include "aam/error.h"
#include "aam/model.h"

namespace aam::test {

// Root of ../shared/data, or "" when absent (tests then GTEST_SKIP()).
std::string DataDir();
// A fresh, empty scratch directory unique to the running test.
std::string TempDir();
// The synthetic cassette model (5 views, default options), built once per
// process and cached.
const Model& CassetteModel();

// An 8-point shape: a 10 x 10 square with a smaller, slightly irregular
// square inside it, and its topology as two closed paths (the inner one
// with `inner_flags`, e.g. kPointInner | kPointHole).
Shape SquareWithInnerSquare();
std::vector<LandmarkInfo> TwoClosedPaths(int inner_flags);

// Mean point-to-point distance between two shapes of the same size.
inline double MeanError(const Shape& a, const Shape& b) { return (a - b).colwise().norm().mean(); }

// Returns the aam::Error message thrown by f, or fails the test.
template <typename F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "threw a non-aam exception: " << e.what();
    return "";
  }
  ADD_FAILURE() << "did not throw";
  return "";
}

}  // namespace aam::test

// Skips the current test with a clear message when ../shared/data is absent.
#define AAM_REQUIRE_DATA(subdir)                                              \
  do {                                                                        \
    if (::aam::test::DataDir().empty())                                       \
      GTEST_SKIP() << "../shared/data is absent: real-data test skipped";     \
    (void)(subdir);                                                           \
  } while (0)
