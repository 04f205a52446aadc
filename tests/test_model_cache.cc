// The synthetic cassette model shared by the tests of one process.
#include <mutex>

#include "aam/model_builder.h"
#include "synthetic.h"
#include "test_util.h"

namespace aam::test {

const Model& CassetteModel() {
  static std::once_flag once;
  static std::unique_ptr<Model> model;
  std::call_once(once, [] {
    model = std::make_unique<Model>(BuildModel(synth::CassetteTrainingSet({}), BuildOptions{}));
  });
  return *model;
}

}  // namespace aam::test
