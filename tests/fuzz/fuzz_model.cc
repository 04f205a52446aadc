// libFuzzer target for Model::Load. A mutated file almost never keeps a
// valid checksum, so each input is also tried with its trailing checksum
// recomputed: that reaches the parser and the validator behind it.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "aam/error.h"
#include "aam/model.h"
#include "fuzz_util.h"
#include "model_data.h"

namespace {

constexpr size_t kChecksumBytes = 8;

// Touches what the fitter indexes without checks, so that ASan sees any
// table the validator should have refused.
void Use(const aam::Model& model) {
  const aam::internal::ModelData& d = aam::internal::DataOf(model);
  for (int level = 0; level < model.num_levels(); ++level) {
    const aam::internal::WarpTable& w = d.levels[level].warp;
    for (size_t t = 0; t < d.triangles.size(); ++t)
      for (int k = 0; k < 3; ++k) (void)w.vertices.col(d.triangles[t][k]);
    for (int t = 0; t + 1 < static_cast<int>(w.triangle_begin.size()); ++t)
      for (int i = w.triangle_begin[t]; i < w.triangle_begin[t + 1]; ++i) (void)w.barycentric.at(3 * i + 2);
    const Eigen::VectorXd c = Eigen::VectorXd::Zero(model.num_params(level));
    (void)model.ShapeInstance(level, c);
    (void)model.RenderInstance(level, c);
  }
  (void)model.Summary();
}

void TryLoad(aam::fuzz::InputFile& file, const uint8_t* data, size_t size) {
  const std::string& path = file.Write(data, size);
  try {
    Use(aam::Model::Load(path));
  } catch (const aam::Error&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static aam::fuzz::InputFile file("fuzz_model");
  TryLoad(file, data, size);
  if (size > kChecksumBytes) {
    std::vector<uint8_t> fixed(data, data + size);
    const uint64_t h = aam::internal::ModelFileChecksum(fixed.data(), size - kChecksumBytes);
    for (size_t i = 0; i < kChecksumBytes; ++i) fixed[size - kChecksumBytes + i] = static_cast<uint8_t>(h >> (8 * i));
    TryLoad(file, fixed.data(), fixed.size());
  }
  return 0;
}
