#include <array>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <sys/resource.h>
#include <sys/stat.h>

#include <gmock/gmock.h>
#include <thread>

#include <gtest/gtest.h>

#include "aam/error.h"
#include "aam/model.h"
#include "model_data.h"
#include "test_util.h"

using aam::test::ErrorOf;

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define AAM_TEST_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define AAM_TEST_SANITIZED 1
#endif
#endif

namespace aam {
namespace {

namespace fs = std::filesystem;
using internal::LevelModel;
using internal::ModelData;
using ::testing::HasSubstr;

constexpr size_t kHeaderBytes = 20;   // "AAMMODEL" + uint32 version + uint64 payload length
constexpr size_t kPayloadLengthAt = 12;
constexpr size_t kChecksumBytes = 8;  // trailing FNV-1a 64

// ---- a small, consistent model built by hand -------------------------

template <typename Derived>
void FillNormal(Eigen::PlainObjectBase<Derived>& m, std::mt19937& rng) {
  std::normal_distribution<double> normal(0, 1);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = static_cast<typename Derived::Scalar>(normal(rng));
}

template <typename Derived>
void FillPositive(Eigen::PlainObjectBase<Derived>& m, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0.01, 10);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
}

// 5 points, 3 triangles, 2 levels (40 and 12 pixels), 3 shape modes,
// 4 texture modes, 5 combined parameters; values with full mantissas plus
// -0 and subnormals, so that any lossy step shows up bitwise.
std::shared_ptr<ModelData> MakeModelData(uint32_t seed, int channels, Predictor predictor) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.01, 1);
  constexpr int n = 5, shape_modes = 3, texture_modes = 4, p = 5;
  auto d = std::make_shared<ModelData>();
  d->num_points = n;
  d->channels = channels;
  d->num_samples = 7;
  for (int i = 0; i < n; ++i)
    d->topology.push_back({i < 3 ? 0 : 1, i < 3 ? 0 : kPointOpenPath | kPointInner, (i + n - 1) % n, (i + 1) % n});
  d->triangles = {{0, 1, 2}, {0, 2, 3}, {0, 3, 4}};
  d->shape.mean.resize(2 * n);
  FillNormal(d->shape.mean, rng);
  d->shape.mean(1) = -0.0;
  d->shape.modes.resize(2 * n, shape_modes);
  FillNormal(d->shape.modes, rng);
  d->shape.modes(3, 1) = std::numeric_limits<double>::denorm_min();
  d->shape.eigenvalues.resize(shape_modes);
  FillPositive(d->shape.eigenvalues, rng);
  d->shape.total_variance = d->shape.eigenvalues.sum() * 1.25;
  d->ws = 1.0 + u(rng);
  d->mean_size = 40 + u(rng);
  d->predictor = predictor;
  for (int level = 0; level < 2; ++level) {
    LevelModel l;
    const int m = level == 0 ? 40 : 12;
    const int texels = m * channels;
    l.ref_scale = 10 * u(rng);
    l.ref_offset << u(rng), u(rng);
    l.warp.width = level == 0 ? 8 : 4;
    l.warp.height = level == 0 ? 6 : 4;
    l.warp.vertices.resize(2, n);
    FillNormal(l.warp.vertices, rng);
    for (int i = 0; i < m; ++i) {
      l.warp.pixel_x.push_back(std::uniform_int_distribution<int>(0, l.warp.width - 1)(rng));
      l.warp.pixel_y.push_back(std::uniform_int_distribution<int>(0, l.warp.height - 1)(rng));
      // Weights of a point inside its triangle: positive, summing to 1.
      float w[3];
      for (float& x : w) x = static_cast<float>(u(rng));
      const float sum = w[0] + w[1] + w[2];
      for (float x : w) l.warp.barycentric.push_back(x / sum);
    }
    l.warp.triangle_begin = {0, m / 3, m / 3, m};  // an empty middle triangle
    l.texture_mean.resize(texels);
    FillNormal(l.texture_mean, rng);
    l.texture_modes.resize(texels, texture_modes);
    FillNormal(l.texture_modes, rng);
    l.texture_modes(2, 2) = std::numeric_limits<float>::denorm_min();
    l.texture_eigenvalues.resize(texture_modes);
    FillPositive(l.texture_eigenvalues, rng);
    l.texture_total_variance = 2 * l.texture_eigenvalues.sum();
    l.combined_modes.resize(shape_modes + texture_modes, p);
    FillNormal(l.combined_modes, rng);
    l.combined_eigenvalues.resize(p);
    FillPositive(l.combined_eigenvalues, rng);
    l.combined_total_variance = 1.5 * l.combined_eigenvalues.sum();
    l.shape_from_params.resize(2 * n, p);
    FillNormal(l.shape_from_params, rng);
    l.texture_from_params.resize(texels, p);
    FillNormal(l.texture_from_params, rng);
    l.predictor.resize(4 + p, texels);
    FillNormal(l.predictor, rng);
    l.error_threshold = u(rng);
    l.convergence_translation = u(rng);
    l.convergence_scale = u(rng);
    l.convergence_rotation = u(rng);
    d->levels.push_back(std::move(l));
  }
  return d;
}

// ---- exact comparison ------------------------------------------------

template <typename A>
void ExpectBitwiseEqual(const A& a, const A& b, const std::string& what) {
  ASSERT_EQ(a.rows(), b.rows()) << what;
  ASSERT_EQ(a.cols(), b.cols()) << what;
  EXPECT_EQ(std::memcmp(a.data(), b.data(), sizeof(typename A::Scalar) * a.size()), 0) << what;
}

template <typename T>
void ExpectBitwiseEqual(const std::vector<T>& a, const std::vector<T>& b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  EXPECT_EQ(std::memcmp(a.data(), b.data(), sizeof(T) * a.size()), 0) << what;
}

void ExpectBitwiseEqual(double a, double b, const std::string& what) {
  EXPECT_EQ(std::memcmp(&a, &b, sizeof a), 0) << what << ": " << a << " vs " << b;
}

void ExpectSameModel(const ModelData& a, const ModelData& b) {
  EXPECT_EQ(a.num_points, b.num_points);
  EXPECT_EQ(a.channels, b.channels);
  EXPECT_EQ(a.num_samples, b.num_samples);
  EXPECT_EQ(a.name, b.name);
  ASSERT_EQ(a.topology.size(), b.topology.size());
  for (size_t i = 0; i < a.topology.size(); ++i) {
    EXPECT_EQ(a.topology[i].path, b.topology[i].path);
    EXPECT_EQ(a.topology[i].flags, b.topology[i].flags);
    EXPECT_EQ(a.topology[i].connects_from, b.topology[i].connects_from);
    EXPECT_EQ(a.topology[i].connects_to, b.topology[i].connects_to);
  }
  EXPECT_EQ(a.triangles, b.triangles);
  ExpectBitwiseEqual(a.shape.mean, b.shape.mean, "shape.mean");
  ExpectBitwiseEqual(a.shape.modes, b.shape.modes, "shape.modes");
  ExpectBitwiseEqual(a.shape.eigenvalues, b.shape.eigenvalues, "shape.eigenvalues");
  ExpectBitwiseEqual(a.shape.total_variance, b.shape.total_variance, "shape.total_variance");
  ExpectBitwiseEqual(a.ws, b.ws, "ws");
  ExpectBitwiseEqual(a.mean_size, b.mean_size, "mean_size");
  EXPECT_EQ(a.predictor, b.predictor);
  ASSERT_EQ(a.levels.size(), b.levels.size());
  for (size_t i = 0; i < a.levels.size(); ++i) {
    const LevelModel& x = a.levels[i];
    const LevelModel& y = b.levels[i];
    const std::string at = "level " + std::to_string(i) + " ";
    ExpectBitwiseEqual(x.ref_scale, y.ref_scale, at + "ref_scale");
    ExpectBitwiseEqual(x.ref_offset, y.ref_offset, at + "ref_offset");
    EXPECT_EQ(x.warp.width, y.warp.width);
    EXPECT_EQ(x.warp.height, y.warp.height);
    ExpectBitwiseEqual(x.warp.vertices, y.warp.vertices, at + "vertices");
    ExpectBitwiseEqual(x.warp.pixel_x, y.warp.pixel_x, at + "pixel_x");
    ExpectBitwiseEqual(x.warp.pixel_y, y.warp.pixel_y, at + "pixel_y");
    ExpectBitwiseEqual(x.warp.barycentric, y.warp.barycentric, at + "barycentric");
    ExpectBitwiseEqual(x.warp.triangle_begin, y.warp.triangle_begin, at + "triangle_begin");
    ExpectBitwiseEqual(x.texture_mean, y.texture_mean, at + "texture_mean");
    ExpectBitwiseEqual(x.texture_modes, y.texture_modes, at + "texture_modes");
    ExpectBitwiseEqual(x.texture_eigenvalues, y.texture_eigenvalues, at + "texture_eigenvalues");
    ExpectBitwiseEqual(x.texture_total_variance, y.texture_total_variance, at + "texture_total_variance");
    ExpectBitwiseEqual(x.combined_modes, y.combined_modes, at + "combined_modes");
    ExpectBitwiseEqual(x.combined_eigenvalues, y.combined_eigenvalues, at + "combined_eigenvalues");
    ExpectBitwiseEqual(x.combined_total_variance, y.combined_total_variance, at + "combined_total_variance");
    ExpectBitwiseEqual(x.shape_from_params, y.shape_from_params, at + "shape_from_params");
    ExpectBitwiseEqual(x.texture_from_params, y.texture_from_params, at + "texture_from_params");
    ExpectBitwiseEqual(x.predictor, y.predictor, at + "predictor");
    ExpectBitwiseEqual(x.error_threshold, y.error_threshold, at + "error_threshold");
    ExpectBitwiseEqual(x.convergence_translation, y.convergence_translation, at + "convergence_translation");
    ExpectBitwiseEqual(x.convergence_scale, y.convergence_scale, at + "convergence_scale");
    ExpectBitwiseEqual(x.convergence_rotation, y.convergence_rotation, at + "convergence_rotation");
  }
}

// ---- bytes -----------------------------------------------------------

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  // A fresh file: ext4 flushes a file truncated over old data on close,
  // which made the thousands of rewrites below take a minute.
  fs::remove(path);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

template <typename T>
void Patch(std::string& bytes, size_t offset, T value) {
  ASSERT_LE(offset + sizeof(T), bytes.size());
  unsigned char raw[sizeof(T)];
  std::memcpy(raw, &value, sizeof(T));  // the test host is little-endian, as the format
  std::memcpy(bytes.data() + offset, raw, sizeof(T));
}

uint64_t Fnv1a64(const std::string& bytes, size_t size) {
  uint64_t h = 14695981039346656037ull;
  for (size_t i = 0; i < size; ++i) {
    h ^= static_cast<unsigned char>(bytes[i]);
    h *= 1099511628211ull;
  }
  return h;
}

// Rewrites the header's payload length to match the file and recomputes the
// trailing checksum, so that a patched, cut or extended file reaches the
// parser.
void FixChecksum(std::string& bytes) {
  Patch<uint64_t>(bytes, kPayloadLengthAt, bytes.size() - kHeaderBytes - kChecksumBytes);
  Patch<uint64_t>(bytes, bytes.size() - kChecksumBytes, Fnv1a64(bytes, bytes.size() - kChecksumBytes));
}

// An independent reading of the layout documented in model_io.cc: where
// every count, rows and cols field lies, and where some scalars and first
// elements lie. Walking a saved file to its end checks the documentation.
struct Layout {
  std::map<std::string, size_t> at;
  std::vector<std::string> size_fields;
  size_t end = 0;
};

Layout WalkLayout(const std::string& b) {
  Layout out;
  size_t pos = kHeaderBytes;
  auto u64 = [&](const std::string& name, bool size_field) {
    out.at[name] = pos;
    if (size_field) out.size_fields.push_back(name);
    uint64_t v;
    std::memcpy(&v, b.data() + pos, 8);
    pos += 8;
    return v;
  };
  auto skip = [&](const std::string& name, size_t bytes) {
    out.at[name] = pos;
    pos += bytes;
  };
  auto vec = [&](const std::string& name, size_t element) {
    uint64_t count = u64(name + ".count", true);
    skip(name + "[0]", count * element);
  };
  auto mat = [&](const std::string& name, size_t element) {
    uint64_t rows = u64(name + ".rows", true);
    uint64_t cols = u64(name + ".cols", true);
    skip(name + "[0]", rows * cols * element);
  };
  skip("num_points", 4);
  skip("channels", 4);
  skip("num_samples", 4);
  vec("topology", 16);
  vec("triangles", 12);
  vec("shape.mean", 8);
  mat("shape.modes", 8);
  vec("shape.eigenvalues", 8);
  skip("shape.total_variance", 8);
  skip("ws", 8);
  skip("mean_size", 8);
  skip("predictor_code", 4);
  vec("name", 1);
  const uint64_t levels = u64("levels.count", true);
  for (uint64_t i = 0; i < levels; ++i) {
    const std::string l = "level" + std::to_string(i) + ".";
    skip(l + "ref_scale", 8);
    skip(l + "ref_offset", 16);
    skip(l + "width", 4);
    skip(l + "height", 4);
    mat(l + "vertices", 8);
    vec(l + "pixel_x", 4);
    vec(l + "pixel_y", 4);
    vec(l + "barycentric", 4);
    vec(l + "triangle_begin", 4);
    vec(l + "texture_mean", 4);
    mat(l + "texture_modes", 4);
    vec(l + "texture_eigenvalues", 8);
    skip(l + "texture_total_variance", 8);
    mat(l + "combined_modes", 8);
    vec(l + "combined_eigenvalues", 8);
    skip(l + "combined_total_variance", 8);
    mat(l + "shape_from_params", 8);
    mat(l + "texture_from_params", 4);
    mat(l + "predictor", 4);
    skip(l + "error_threshold", 8);
    skip(l + "convergence_translation", 8);
    skip(l + "convergence_scale", 8);
    skip(l + "convergence_rotation", 8);
  }
  out.end = pos;
  return out;
}


// Caps the address space so that an allocation of gigabytes fails loudly
// (std::bad_alloc, which ErrorOf reports) instead of being overcommitted.
// Sanitizers reserve terabytes of shadow memory, so they keep the limit off.
class AddressSpaceLimit {
 public:
  explicit AddressSpaceLimit(rlim_t bytes) {
#ifndef AAM_TEST_SANITIZED
    if (getrlimit(RLIMIT_AS, &saved_) == 0) {
      rlimit lower = saved_;
      lower.rlim_cur = std::min<rlim_t>(bytes, saved_.rlim_max);
      active_ = setrlimit(RLIMIT_AS, &lower) == 0;
    }
#else
    (void)bytes;
#endif
  }
  ~AddressSpaceLimit() {
    if (active_) setrlimit(RLIMIT_AS, &saved_);
  }

 private:
  rlimit saved_{};
  bool active_ = false;
};

class ModelIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = (fs::path(test::TempDir()) / "model.aam").string();
    data_ = MakeModelData(5, 1, Predictor::kRegression);
    internal::Freeze(*data_).Save(path_);
    bytes_ = ReadBytes(path_);
    layout_ = WalkLayout(bytes_);
    ASSERT_EQ(layout_.end, bytes_.size() - kChecksumBytes) << "the layout documented in model_io.cc";
  }

  // Writes `bytes` as the model file and returns Load's error message.
  std::string LoadError(const std::string& bytes) {
    WriteBytes(path_, bytes);
    return ErrorOf([&] { Model::Load(path_); });
  }

  size_t At(const std::string& name) const {
    auto it = layout_.at.find(name);
    EXPECT_NE(it, layout_.at.end()) << name;
    return it == layout_.at.end() ? 0 : it->second;
  }

  std::string path_;
  std::shared_ptr<ModelData> data_;
  std::string bytes_;
  Layout layout_;
};

// ---- tests -----------------------------------------------------------

TEST(ModelIo, SaveLoadRoundTripIsBitwiseExact) {
  const std::string dir = test::TempDir();
  int seed = 0;
  for (int channels : {1, 3}) {
    for (Predictor predictor : {Predictor::kRegression, Predictor::kJacobian}) {
      std::shared_ptr<ModelData> d = MakeModelData(++seed, channels, predictor);
      const std::string path = (fs::path(dir) / ("m" + std::to_string(seed) + ".aam")).string();
      internal::Freeze(*d).Save(path);
      Model loaded = Model::Load(path);
      ExpectSameModel(*d, internal::DataOf(loaded));
      EXPECT_EQ(loaded.num_points(), 5);
      EXPECT_EQ(loaded.num_levels(), 2);
      EXPECT_EQ(loaded.channels(), channels);
      // Saving the loaded model reproduces the file byte for byte.
      const std::string again = path + ".again";
      loaded.Save(again);
      EXPECT_EQ(ReadBytes(again), ReadBytes(path));
    }
  }
}

TEST(ModelIo, SaveReplacesAtomicallyAndLeavesNoTemporaryFile) {
  const std::string dir = test::TempDir();
  const std::string path = (fs::path(dir) / "model.aam").string();
  std::shared_ptr<ModelData> first = MakeModelData(1, 1, Predictor::kRegression);
  std::shared_ptr<ModelData> second = MakeModelData(2, 3, Predictor::kJacobian);
  internal::Freeze(*first).Save(path);
  internal::Freeze(*second).Save(path);
  ExpectSameModel(*second, internal::DataOf(Model::Load(path)));
  int files = 0;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    EXPECT_EQ(e.path().filename(), "model.aam");
    ++files;
  }
  EXPECT_EQ(files, 1);
  EXPECT_EQ(fs::status(path).permissions() & fs::perms::others_read, fs::perms::others_read);
}

// LoadShared: one file, loaded once per process while a Model of it lives
// (the data is the same object); Load, a changed file or another file get
// their own.
TEST(ModelIo, LoadSharedReadsAFileOncePerProcess) {
  const std::string dir = test::TempDir();
  const std::string path = (fs::path(dir) / "shared.aam").string();
  const std::string other = (fs::path(dir) / "other.aam").string();
  internal::Freeze(*MakeModelData(1, 1, Predictor::kRegression)).Save(path);
  internal::Freeze(*MakeModelData(2, 1, Predictor::kRegression)).Save(other);
  const Model a = Model::LoadShared(path);
  const Model b = Model::LoadShared(path);
  EXPECT_EQ(&a.triangles(), &b.triangles()) << "a second load of the same file read it again";
  EXPECT_EQ(internal::DataOf(a).identity, internal::DataOf(b).identity);
  EXPECT_NE(&Model::Load(path).triangles(), &a.triangles()) << "Load() always reads the file";
  EXPECT_NE(&Model::LoadShared(other).triangles(), &a.triangles());
  // A hard link is the same file.
  fs::create_hard_link(path, path + ".link");
  EXPECT_EQ(&Model::LoadShared(path + ".link").triangles(), &a.triangles());
  // A file replaced (new inode, maybe new size and time) is read again.
  std::shared_ptr<ModelData> changed = MakeModelData(3, 3, Predictor::kJacobian);
  internal::Freeze(*changed).Save(path);
  const Model c = Model::LoadShared(path);
  EXPECT_NE(&c.triangles(), &a.triangles());
  ExpectSameModel(*changed, internal::DataOf(c));
  EXPECT_EQ(c.channels(), 3);
  // Errors are Load()'s.
  EXPECT_THROW(Model::LoadShared((fs::path(dir) / "missing.aam").string()), Error);
  // Concurrent loads from many threads, while one Model of the file lives,
  // all share it.
  const Model keep = Model::LoadShared(other);
  std::vector<std::thread> threads;
  std::vector<const void*> seen(8);
  for (size_t t = 0; t < seen.size(); ++t)
    threads.emplace_back([&, t] {
      const Model m = Model::LoadShared(other);
      seen[t] = &m.triangles();
    });
  for (std::thread& t : threads) t.join();
  for (const void* p : seen) EXPECT_EQ(p, &keep.triangles());
}

TEST(ModelIo, SaveFailuresThrowNamingTheFile) {
  const std::string path = (fs::path(test::TempDir()) / "no_such_dir" / "model.aam").string();
  EXPECT_THAT(ErrorOf([&] { internal::Freeze(*MakeModelData(1, 1, Predictor::kRegression)).Save(path); }),
              HasSubstr(path));
  std::shared_ptr<ModelData> bad = MakeModelData(1, 1, Predictor::kRegression);
  bad->levels[1].predictor.resize(3, 3);
  const std::string ok_dir = (fs::path(test::TempDir()) / "bad.aam").string();
  std::string message = ErrorOf([&] { internal::Freeze(*bad).Save(ok_dir); });
  EXPECT_THAT(message, HasSubstr("bad.aam"));
  EXPECT_THAT(message, HasSubstr("level 1 predictor is 3x3, expected 9x12"));
  EXPECT_FALSE(fs::exists(ok_dir));
}

TEST_F(ModelIoTest, MissingAndEmptyFilesAreRejected) {
  const std::string absent = path_ + ".absent";
  EXPECT_THAT(ErrorOf([&] { Model::Load(absent); }), HasSubstr(absent + ": no such model file"));
  EXPECT_THAT(LoadError(""), HasSubstr(path_ + ": not an AAM model file"));
  EXPECT_THAT(LoadError("AAMMODEL"), HasSubstr(path_ + ": truncated"));

  // A sparse file just over the limit is refused before anything is read.
  const std::string huge = path_ + ".huge";
  WriteBytes(huge, bytes_);
  fs::resize_file(huge, (uintmax_t{2} << 30) + 1);
  EXPECT_THAT(ErrorOf([&] { Model::Load(huge); }),
              HasSubstr(huge + ": oversized: the file is 2147483649 bytes, its header declares " +
                        std::to_string(bytes_.size())));
  fs::remove(huge);
}

TEST_F(ModelIoTest, TruncationAtEveryOffsetIsRejected) {
  for (size_t cut = 0; cut < bytes_.size(); ++cut) {
    std::string message = LoadError(bytes_.substr(0, cut));
    EXPECT_THAT(message, HasSubstr(path_ + ": ")) << "cut at " << cut;
    if (cut >= kHeaderBytes + kChecksumBytes) {
      EXPECT_THAT(message, HasSubstr(path_ + ": truncated: the file is " + std::to_string(cut) +
                                     " bytes, its header declares " + std::to_string(bytes_.size())))
          << "cut at " << cut;
    }
  }
}

TEST_F(ModelIoTest, TruncationWithAValidChecksumIsCaughtByTheParser) {
  // Every field boundary and every 1/50th of the file, each cut followed by
  // a correct checksum, so only the parser's bounds checks stand in the way.
  std::vector<size_t> cuts;
  for (const auto& [name, offset] : layout_.at) cuts.push_back(offset);
  for (int k = 0; k < 50; ++k) cuts.push_back(kHeaderBytes + (bytes_.size() - kHeaderBytes - kChecksumBytes) * k / 50);
  for (size_t cut : cuts) {
    for (size_t extra : {size_t{0}, size_t{3}}) {  // on and just past the boundary
      const size_t end = std::min(cut + extra, bytes_.size() - kChecksumBytes - 1);
      std::string truncated = bytes_.substr(0, end) + std::string(kChecksumBytes, '\0');
      FixChecksum(truncated);
      std::string message = LoadError(truncated);
      EXPECT_THAT(message, HasSubstr(path_ + ": ")) << "cut at " << end;
      EXPECT_THAT(message, HasSubstr("truncated")) << "cut at " << end;
    }
  }
}

TEST_F(ModelIoTest, TrailingBytesWithAValidChecksumAreRejected) {
  std::string longer = bytes_.substr(0, bytes_.size() - kChecksumBytes) + std::string(4 + kChecksumBytes, '\0');
  FixChecksum(longer);
  EXPECT_THAT(LoadError(longer), HasSubstr("4 unexpected bytes after the last level"));
}

TEST_F(ModelIoTest, EverySingleBitFlipIsCaught) {
  for (size_t i = 0; i < bytes_.size(); ++i) {
    // All eight bits of the header and of the checksum, one bit elsewhere.
    const bool all_bits = i < kHeaderBytes || i >= bytes_.size() - kChecksumBytes;
    for (int bit = all_bits ? 0 : static_cast<int>(i % 8); bit < (all_bits ? 8 : static_cast<int>(i % 8) + 1); ++bit) {
      std::string flipped = bytes_;
      flipped[i] = static_cast<char>(flipped[i] ^ (1 << bit));
      const std::string message = LoadError(flipped);
      // A flipped payload length no longer matches the file's size (or
      // exceeds the limit): "... the file is N bytes, its header declares M"
      // or "the header declares a payload of N bytes".
      // The version 3 -> 2 flip names a readable version: the checksum
      // catches that one.
      const bool to_version_2 = i == 8 && bit == 0;
      const char* want = i < 8 ? "not an AAM model file (bad magic)"
                         : to_version_2 ? "checksum mismatch"
                         : i < kPayloadLengthAt ? "unsupported model format version"
                         : i < kHeaderBytes ? ""
                                            : "checksum mismatch";
      EXPECT_THAT(message, HasSubstr(path_ + ": " + want)) << "byte " << i << " bit " << bit;
      if (i >= kPayloadLengthAt && i < kHeaderBytes) {
        EXPECT_THAT(message, HasSubstr("header declares")) << "byte " << i << " bit " << bit;
      }
    }
  }
}

TEST_F(ModelIoTest, WrongMagicAndWrongVersionAreNamed) {
  std::string wrong = bytes_;
  wrong[7] = 'X';
  EXPECT_THAT(LoadError(wrong), HasSubstr(path_ + ": not an AAM model file (bad magic)"));
  wrong = bytes_;
  Patch<uint32_t>(wrong, 8, 4);
  FixChecksum(wrong);
  EXPECT_THAT(LoadError(wrong),
              HasSubstr(path_ + ": unsupported model format version 4 (this build reads versions 2 to 3"));
  // Version 1 (no payload length) is named as such, not misread.
  Patch<uint32_t>(wrong, 8, 1);
  EXPECT_THAT(LoadError(wrong),
              HasSubstr(path_ + ": unsupported model format version 1 (this build reads versions 2 to 3"));
  EXPECT_THAT(LoadError("<html>not a model at all</html>"), HasSubstr("bad magic"));
}

// Version 3 added the class name after the predictor code; a version 2
// file (the same bytes without it) still loads, as the default class.
TEST_F(ModelIoTest, TheClassNameRoundTripsAndVersion2FilesReadAsTheDefault) {
  EXPECT_EQ(Model::Load(path_).name(), kDefaultModelName);
  std::shared_ptr<ModelData> named = MakeModelData(5, 1, Predictor::kRegression);
  named->name = "cassette-2.b_x";
  internal::Freeze(*named).Save(path_);
  EXPECT_EQ(Model::Load(path_).name(), "cassette-2.b_x");
  EXPECT_EQ(Model::Load(path_).Summary().name, "cassette-2.b_x");

  std::string v2 = bytes_;
  const size_t at = At("name.count");
  uint64_t length = 0;
  std::memcpy(&length, v2.data() + at, 8);
  ASSERT_EQ(length, std::string(kDefaultModelName).size());
  v2.erase(at, 8 + length);
  Patch<uint32_t>(v2, 8, 2);
  FixChecksum(v2);
  WriteBytes(path_, v2);
  const Model old = Model::Load(path_);
  EXPECT_EQ(old.name(), kDefaultModelName);
  ExpectSameModel(*data_, internal::DataOf(old));
  // The same bytes labelled version 3 are misaligned from the name on: a
  // clear error, not a misread model.
  Patch<uint32_t>(v2, 8, 3);
  FixChecksum(v2);
  EXPECT_THAT(LoadError(v2), HasSubstr(path_ + ": "));
}

TEST_F(ModelIoTest, ClassNamesThatCannotBeAnRoiTypeAreRefused) {
  for (const char* bad : {"", "9lives", "face detector", "a\"b", "caf\xc3\xa9", "x/y"}) {
    std::shared_ptr<ModelData> d = MakeModelData(5, 1, Predictor::kRegression);
    d->name = bad;
    // Save refuses it (the validator runs on save) ...
    EXPECT_THAT(ErrorOf([&] { internal::Freeze(*d).Save(path_ + ".named"); }), HasSubstr("class name"))
        << bad;
    // ... and so does Load, for a file written by other means.
    std::string bytes = bytes_;
    const size_t at = At("name.count");
    bytes.erase(at, 8 + std::string(kDefaultModelName).size());
    std::string field(8, '\0');
    const uint64_t n = std::strlen(bad);
    std::memcpy(field.data(), &n, 8);
    bytes.insert(at, field + bad);
    FixChecksum(bytes);
    EXPECT_THAT(LoadError(bytes), HasSubstr(path_ + ": the class name ")) << bad;
  }
  std::shared_ptr<ModelData> longest = MakeModelData(5, 1, Predictor::kRegression);
  longest->name = std::string(64, 'a');
  EXPECT_NO_THROW(internal::Freeze(*longest).Save(path_ + ".long"));
  longest->name += 'a';
  EXPECT_THAT(ErrorOf([&] { internal::Freeze(*longest).Save(path_ + ".long"); }),
              HasSubstr("65 characters long"));
}

// Short names: $AAM_MODEL_PATH first, then the shipped models (this test
// runs from the build tree: the source tree's models/); paths and names of
// existing files are taken as they are; an unknown name lists where it was
// looked for.
TEST_F(ModelIoTest, ShortModelNamesResolveThroughTheModelPathThenTheShippedModels) {
  EXPECT_EQ(ResolveModelPath(path_), path_);
  EXPECT_EQ(ResolveModelPath("no/such/dir/face"), "no/such/dir/face");
  EXPECT_EQ(ResolveModelPath("absent.aam"), "absent.aam");
  ::unsetenv("AAM_MODEL_PATH");
  const std::string shipped = ResolveModelPath("face");
  EXPECT_EQ(fs::path(shipped).filename(), "face.aam");
  EXPECT_EQ(fs::path(shipped).parent_path().filename(), "models");
  EXPECT_EQ(Model::Load(shipped).name(), "face");

  const std::string dir = test::TempDir();
  fs::create_directories(dir + "/a");
  fs::create_directories(dir + "/b");
  WriteBytes(dir + "/b/mine.aam", bytes_);
  WriteBytes(dir + "/b/face.aam", bytes_);
  ::setenv("AAM_MODEL_PATH", (dir + "/a::" + dir + "/b").c_str(), 1);
  EXPECT_EQ(ResolveModelPath("mine"), dir + "/b/mine.aam");
  EXPECT_EQ(ResolveModelPath("face"), dir + "/b/face.aam") << "AAM_MODEL_PATH comes first";
  const std::string error = ErrorOf([] { ResolveModelPath("nothing-here"); });
  EXPECT_THAT(error, HasSubstr("model 'nothing-here'"));
  EXPECT_THAT(error, HasSubstr(dir + "/a, " + dir + "/b, "));
  EXPECT_THAT(error, HasSubstr("/models"));
  ::unsetenv("AAM_MODEL_PATH");
}

TEST_F(ModelIoTest, SizeFieldsClaimingBillionsAreRejectedBeforeAllocating) {
  ASSERT_GE(layout_.size_fields.size(), 40u);  // 7 + 2 levels x 19
  AddressSpaceLimit limit(rlim_t{4} << 30);
  for (const std::string& name : layout_.size_fields) {
    for (uint64_t claim : {uint64_t{3000000000}, uint64_t{1} << 32, uint64_t{1} << 62, ~uint64_t{0},
                           uint64_t{bytes_.size()}}) {
      std::string hostile = bytes_;
      Patch<uint64_t>(hostile, At(name), claim);
      FixChecksum(hostile);
      const std::string message = LoadError(hostile);
      EXPECT_THAT(message, HasSubstr(path_ + ": ")) << name << " = " << claim;
    }
  }
  // The message says which field lied.
  std::string hostile = bytes_;
  Patch<uint64_t>(hostile, At("level1.predictor.cols"), 3000000000);
  FixChecksum(hostile);
  EXPECT_THAT(LoadError(hostile), HasSubstr("level 1 predictor claims 9x3000000000 elements"));
}

TEST_F(ModelIoTest, InconsistentFieldsAreRejectedWithTheirName) {
  const float kNanF = std::numeric_limits<float>::quiet_NaN();
  const double kInf = std::numeric_limits<double>::infinity();
  struct Case {
    const char* what;
    std::function<void(std::string&)> patch;
    const char* message;
  };
  auto swap_dims = [&](const std::string& name) {
    return [this, name](std::string& b) {
      uint64_t rows, cols;
      std::memcpy(&rows, b.data() + At(name + ".rows"), 8);
      std::memcpy(&cols, b.data() + At(name + ".cols"), 8);
      Patch<uint64_t>(b, At(name + ".rows"), cols);
      Patch<uint64_t>(b, At(name + ".cols"), rows);
    };
  };
  // Moves one 4-byte element from vector `from` to the vector just before it.
  auto move_element = [&](const std::string& to, const std::string& from) {
    return [this, to, from](std::string& b) {
      uint64_t a, c;
      std::memcpy(&a, b.data() + At(to + ".count"), 8);
      std::memcpy(&c, b.data() + At(from + ".count"), 8);
      Patch<uint64_t>(b, At(to + ".count"), a + 1);
      // The element count field of `from` moves 4 bytes forward with it.
      std::string rest = b.substr(At(from + ".count") + 8);
      b.resize(At(from + ".count"));
      b.append(4, '\0');
      std::string count(8, '\0');
      uint64_t less = c - 1;
      std::memcpy(count.data(), &less, 8);
      b += count;
      b += rest.substr(4);
    };
  };
  const std::vector<Case> cases = {
      {"one point", [&](std::string& b) { Patch<int32_t>(b, At("num_points"), 1); }, "num_points 1 is outside [2, 100000]"},
      {"huge point count", [&](std::string& b) { Patch<int32_t>(b, At("num_points"), 2147483647); }, "num_points 2147483647"},
      {"two channels", [&](std::string& b) { Patch<int32_t>(b, At("channels"), 2); }, "channels 2 is not 1 or 3"},
      {"negative samples", [&](std::string& b) { Patch<int32_t>(b, At("num_samples"), -1); }, "num_samples -1"},
      {"topology index", [&](std::string& b) { Patch<int32_t>(b, At("topology[0]") + 12, 5); }, "topology entry 0 is invalid"},
      {"triangle index", [&](std::string& b) { Patch<int32_t>(b, At("triangles[0]") + 4, 5); }, "triangle 0 has vertex 5 outside [0, 4]"},
      {"negative triangle index", [&](std::string& b) { Patch<int32_t>(b, At("triangles[0]") + 12, -1); }, "triangle 1 has vertex -1"},
      {"degenerate triangle", [&](std::string& b) { Patch<int32_t>(b, At("triangles[0]"), 1); }, "triangle 0 repeats a vertex"},
      {"NaN in the mean", [&](std::string& b) { Patch<double>(b, At("shape.mean[0]") + 8, std::nan("")); }, "shape mean holds a NaN"},
      {"shape modes transposed", swap_dims("shape.modes"), "shape modes is 3x10, expected 10x10"},
      {"zero ws", [&](std::string& b) { Patch<double>(b, At("ws"), 0.0); }, "ws = 0"},
      {"infinite mean size", [&](std::string& b) { Patch<double>(b, At("mean_size"), kInf); }, "mean_size"},
      {"negative total variance", [&](std::string& b) { Patch<double>(b, At("shape.total_variance"), -1.0); }, "shape total_variance"},
      {"predictor code", [&](std::string& b) { Patch<int32_t>(b, At("predictor_code"), 2); }, "unknown predictor code 2"},
      {"no levels", [&](std::string& b) { Patch<uint64_t>(b, At("levels.count"), 0); }, "level count 0 is outside [1, 8]"},
      {"nine levels", [&](std::string& b) { Patch<uint64_t>(b, At("levels.count"), 9); }, "level count 9"},
      {"negative ref_scale", [&](std::string& b) { Patch<double>(b, At("level0.ref_scale"), -2.0); }, "level 0 ref_scale"},
      {"NaN ref_offset", [&](std::string& b) { Patch<double>(b, At("level1.ref_offset") + 8, std::nan("")); }, "level 1 ref_offset holds a NaN"},
      {"zero width", [&](std::string& b) { Patch<int32_t>(b, At("level0.width"), 0); }, "level 0 reference frame 0x6"},
      {"vertices with 5 rows", swap_dims("level0.vertices"), "level 0 warp vertices has 5 rows, expected 2"},
      {"pixel on the right border", [&](std::string& b) { Patch<int32_t>(b, At("level0.pixel_x[0]"), 8); }, "level 0 warp pixel 0 (8,"},
      {"negative pixel", [&](std::string& b) { Patch<int32_t>(b, At("level1.pixel_y[0]") + 4, -1); }, "level 1 warp pixel 1"},
      {"pixel_y longer than pixel_x", move_element("level0.pixel_x", "level0.pixel_y"), "level 0 warp pixel_y has 39 elements, expected 41"},
      {"barycentric longer", move_element("level0.barycentric", "level0.triangle_begin"), "level 0 warp barycentric has 121 elements, expected 120"},
      {"NaN barycentric", [&](std::string& b) { Patch<float>(b, At("level0.barycentric[0]"), kNanF); }, "level 0 warp barycentric holds a NaN"},
      {"triangle_begin not from 0", [&](std::string& b) { Patch<int32_t>(b, At("level0.triangle_begin[0]"), 1); }, "triangle_begin must run from 0 to 40"},
      {"triangle_begin decreasing", [&](std::string& b) { Patch<int32_t>(b, At("level1.triangle_begin[0]") + 4, 11); }, "level 1 warp triangle_begin decreases"},
      {"triangle_begin longer", move_element("level0.triangle_begin", "level0.texture_mean"), "level 0 warp triangle_begin has 5 elements, expected 4"},
      {"texture modes transposed", swap_dims("level0.texture_modes"), "level 0 texture_modes is 4x40, expected 40x40"},
      {"combined modes transposed", swap_dims("level1.combined_modes"), "level 1 combined_modes is 5x7, expected 7x7"},
      {"shape_from_params transposed", swap_dims("level0.shape_from_params"), "level 0 shape_from_params is 5x10, expected 10x5"},
      {"texture_from_params transposed", swap_dims("level1.texture_from_params"), "level 1 texture_from_params is 5x12, expected 12x5"},
      {"predictor transposed", swap_dims("level0.predictor"), "level 0 predictor is 40x9, expected 9x40"},
      {"infinite predictor", [&](std::string& b) { Patch<float>(b, At("level1.predictor[0]"), std::numeric_limits<float>::infinity()); }, "level 1 predictor holds a NaN or infinite value"},
      {"NaN texture mode", [&](std::string& b) { Patch<float>(b, At("level0.texture_modes[0]"), kNanF); }, "level 0 texture_modes holds"},
      {"NaN combined eigenvalue", [&](std::string& b) { Patch<double>(b, At("level0.combined_eigenvalues[0]"), std::nan("")); }, "level 0 combined eigenvalue 0 is nan"},
      {"negative threshold", [&](std::string& b) { Patch<double>(b, At("level0.error_threshold"), -1.0); }, "level 0 error_threshold"},
      {"infinite rotation", [&](std::string& b) { Patch<double>(b, At("level1.convergence_rotation"), kInf); }, "level 1 convergence_rotation"},
      {"NaN scale", [&](std::string& b) { Patch<double>(b, At("level1.convergence_scale"), std::nan("")); }, "level 1 convergence_scale"},
  };
  for (const Case& c : cases) {
    std::string hostile = bytes_;
    c.patch(hostile);
    FixChecksum(hostile);
    const std::string message = LoadError(hostile);
    EXPECT_THAT(message, HasSubstr(path_ + ": ")) << c.what;
    EXPECT_THAT(message, HasSubstr(c.message)) << c.what;
  }
}

// ---- invariants the per-frame code indexes by --------------------------

TEST_F(ModelIoTest, BarycentricWeightsOutsideTheTriangleAreRejected) {
  // The probe's file: every second weight of each level set to 1e6, which
  // sent SampleTexture's fast path far outside the image (SIGSEGV).
  std::string hostile = bytes_;
  for (int level : {0, 1}) {
    const size_t at = At("level" + std::to_string(level) + ".barycentric[0]");
    const size_t count = data_->levels[static_cast<size_t>(level)].warp.barycentric.size();
    for (size_t i = 1; i < count; i += 2) Patch<float>(hostile, at + 4 * i, 1e6f);
  }
  FixChecksum(hostile);
  EXPECT_THAT(LoadError(hostile), HasSubstr(path_ + ": level 0 warp barycentric weight 1 is 1e+06, outside [0, 1]"));

  struct Case {
    const char* what;
    std::string level;
    std::vector<std::pair<size_t, float>> weights;  // index, value
    const char* message;
  };
  const std::vector<Case> cases = {
      // A weight of 3: valgrind's invalid reads in SampleTexture.
      {"three", "level1", {{17, 3.f}}, "level 1 warp barycentric weight 17 is 3, outside [0, 1]"},
      {"negative", "level0", {{4, -0.01f}}, "level 0 warp barycentric weight 4 is -0.01, outside [0, 1]"},
      {"sum 1.5", "level0", {{6, 0.5f}, {7, 0.5f}, {8, 0.5f}}, "level 0 warp barycentric weights of sample 2 sum to 1.5, not 1"},
      {"sum 0.9", "level1", {{0, 0.3f}, {1, 0.3f}, {2, 0.3f}}, "level 1 warp barycentric weights of sample 0 sum to 0.9"},
  };
  for (const Case& c : cases) {
    std::string b = bytes_;
    for (const auto& [i, value] : c.weights) Patch<float>(b, At(c.level + ".barycentric[0]") + 4 * i, value);
    FixChecksum(b);
    EXPECT_THAT(LoadError(b), HasSubstr(path_ + ": " + c.message)) << c.what;
  }
}

TEST_F(ModelIoTest, WeightsOnTheTriangleEdgesWithinFloatRoundingLoad) {
  // What BuildWarpTable writes for pixels on a vertex or an edge: exact 0
  // and 1, and float-rounded weights a few 1e-8 off.
  std::string edge = bytes_;
  const size_t at = At("level0.barycentric[0]");
  const float weights[6] = {1.f, 0.f, 0.f, -3e-8f, 0.5f, 0.5f + 6e-8f};
  for (size_t i = 0; i < 6; ++i) Patch<float>(edge, at + 4 * i, weights[i]);
  FixChecksum(edge);
  WriteBytes(path_, edge);
  const Model loaded = Model::Load(path_);
  const std::vector<float>& b = internal::DataOf(loaded).levels[0].warp.barycentric;
  for (size_t i = 0; i < 6; ++i) EXPECT_EQ(b[i], weights[i]) << i;
}

TEST_F(ModelIoTest, FieldsThePerFrameCodeDividesOrAllocatesByAreRejected) {
  struct Case {
    const char* what;
    std::function<void(std::string&)> patch;
    const char* message;
  };
  const std::vector<Case> cases = {
      {"negative shape eigenvalue", [&](std::string& b) { Patch<double>(b, At("shape.eigenvalues[0]"), -1.0); },
       "shape eigenvalue 0 is -1, not a finite value >= 0"},
      {"negative texture eigenvalue", [&](std::string& b) { Patch<double>(b, At("level1.texture_eigenvalues[0]") + 8, -2.0); },
       "level 1 texture eigenvalue 1 is -2, not a finite value >= 0"},
      {"negative combined eigenvalue", [&](std::string& b) { Patch<double>(b, At("level0.combined_eigenvalues[0]") + 16, -0.5); },
       "level 0 combined eigenvalue 2 is -0.5"},
      {"zero mean size", [&](std::string& b) { Patch<double>(b, At("mean_size"), 0.0); },
       "mean_size = 0 is not in [1, 1e+06] pixels"},
      // Found by fuzz_model_fields (CI, stop 19): the initialiser's widest
      // scale, mean_size x max_scale, overflowed to inf and its count of
      // search scales was cast to int (UBSan, initialiser.cc:92).
      {"mean size 1e308", [&](std::string& b) { Patch<double>(b, At("mean_size"), 1e308); },
       "mean_size = 1e+308 is not in [1, 1e+06] pixels"},
      // A mean shape spanning 2e308 units has an infinite extent, so every
      // scale taken from a box is 0.
      {"astronomic mean shape",
       [&](std::string& b) {
         Patch<double>(b, At("shape.mean[0]"), 1e308);
         Patch<double>(b, At("shape.mean[0]") + 16, -1e308);
       },
       "shape mean spans inf x"},
      {"flat mean shape",
       [&](std::string& b) {
         for (size_t i = 0; i < 5; ++i) {
           Patch<double>(b, At("shape.mean[0]") + 16 * i, 0.5 * static_cast<double>(i));
           Patch<double>(b, At("shape.mean[0]") + 16 * i + 8, 0.25);
         }
       },
       "shape mean spans 2 x 0 model units, a degenerate shape"},
      {"more pixels than the frame",
       [&](std::string& b) { Patch<int32_t>(b, At("level1.width"), 2); Patch<int32_t>(b, At("level1.height"), 4); },
       "level 1 warp has 12 pixels, more than its 2x4 reference frame holds"},
      // Found by fuzz_model_fields: the initialiser's count of search
      // scales overflowed to inf (UBSan: inf cast to int).
      {"convergence scale 1e300", [&](std::string& b) { Patch<double>(b, At("level1.convergence_scale"), 1e300); },
       "level 1 convergence_scale = 1e+300 is outside [0, 1]"},
      {"convergence translation 1e6", [&](std::string& b) { Patch<double>(b, At("level0.convergence_translation"), 1e6); },
       "level 0 convergence_translation = 1e+06 is outside [0, 10]"},
      {"a 4-gigapixel frame",
       [&](std::string& b) { Patch<int32_t>(b, At("level0.width"), 65536); Patch<int32_t>(b, At("level0.height"), 65536); },
       "level 0 reference frame 65536x65536 has more than 16777216 pixels"},
  };
  for (const Case& c : cases) {
    std::string hostile = bytes_;
    c.patch(hostile);
    FixChecksum(hostile);
    EXPECT_THAT(LoadError(hostile), HasSubstr(path_ + ": " + c.message)) << c.what;
  }
  // Mode counts beyond the dimension they span (a PCA of d-dimensional data
  // has at most d modes) would size the project-out Jacobian by them; Save
  // runs the same validation.
  auto save_error = [&](const std::function<void(ModelData&)>& edit) {
    auto d = std::make_shared<ModelData>(*data_);
    edit(*d);
    return ErrorOf([&] { internal::Freeze(*d).Save(path_ + ".bad"); });
  };
  EXPECT_THAT(save_error([](ModelData& d) {
                d.shape.modes.setZero(10, 11);
                d.shape.eigenvalues.setOnes(11);
              }),
              HasSubstr("shape mode count 11 exceeds 2 x num_points 10"));
  EXPECT_THAT(save_error([](ModelData& d) {
                d.levels[1].texture_modes.setZero(12, 13);
                d.levels[1].texture_eigenvalues.setOnes(13);
              }),
              HasSubstr("level 1 texture mode count 13 exceeds the texture length 12"));
  EXPECT_THAT(save_error([](ModelData& d) { d.levels[0].combined_modes.setZero(7, 8); }),
              HasSubstr("level 0 combined mode count 8 exceeds the shape and texture mode count 7"));
}

// ---- the file before the payload ------------------------------------

TEST(ModelIo, ASparseTwoGigabyteFileIsRefusedFromItsHeaderAlone) {
  // The probe's file: a header, then 2 GB of holes. Reading it took 2.1 GB
  // and 35 s; the header alone must decide. Bounds are generous: refusing
  // takes microseconds and a few KB, reading the file seconds and 2 GB.
  constexpr uintmax_t kSparseBytes = 2147483632;
  constexpr double kMaxSeconds = 2.0;
  constexpr long kMaxExtraRssKb = 64 * 1024;
  const std::string path = (fs::path(test::TempDir()) / "model.aam").string();
  internal::Freeze(*MakeModelData(5, 1, Predictor::kRegression)).Save(path);
  const std::string model = ReadBytes(path);
  const std::string valid_header = model.substr(0, kHeaderBytes);
  std::string declares_all = valid_header;
  Patch<uint64_t>(declares_all, kPayloadLengthAt, kSparseBytes - kHeaderBytes - kChecksumBytes);
  struct Case {
    const char* what;
    std::string header;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"version 1 header", std::string("AAMMODEL\001\000\000\000", 12), "unsupported model format version 1"},
      {"a small model's header", valid_header,
       "oversized: the file is 2147483632 bytes, its header declares " + std::to_string(model.size())},
      {"a header declaring it all", declares_all,
       "the header declares a payload of 2147483604 bytes, more than any model (limit 1 GiB)"},
  };
  const std::string big = path + ".big";
  for (const Case& c : cases) {
    WriteBytes(big, c.header);
    fs::resize_file(big, kSparseBytes);
    rusage before{}, after{};
    getrusage(RUSAGE_SELF, &before);
    const auto start = std::chrono::steady_clock::now();
    const std::string message = ErrorOf([&] { Model::Load(big); });
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    getrusage(RUSAGE_SELF, &after);
    EXPECT_THAT(message, HasSubstr(big + ": " + c.message)) << c.what;
    EXPECT_LT(seconds, kMaxSeconds) << c.what;
    EXPECT_LT(after.ru_maxrss - before.ru_maxrss, kMaxExtraRssKb) << c.what;
  }
  fs::remove(big);
}

TEST(ModelIo, DirectoriesAndFifosAreNamedForWhatTheyAre) {
  const std::string dir = test::TempDir();
  const std::string model_path = (fs::path(dir) / "model.aam").string();
  internal::Freeze(*MakeModelData(5, 1, Predictor::kRegression)).Save(model_path);
  EXPECT_THAT(ErrorOf([&] { Model::Load(dir); }), HasSubstr(dir + ": is a directory, not a model file"));
  // Opening a FIFO for reading blocks until a writer appears: if Load
  // opened it, this test would hang (and fail on meson's timeout).
  const std::string fifo = model_path + ".fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0) << fifo;
  EXPECT_THAT(ErrorOf([&] { Model::Load(fifo); }), HasSubstr(fifo + ": is not a regular file (a FIFO"));
  fs::remove(fifo);
  // A path through a regular file is simply absent.
  EXPECT_THAT(ErrorOf([&] { Model::Load(model_path + "/model.aam"); }), HasSubstr(": no such model file"));
}

TEST(ModelIo, FuzzSeedLoads) {
  const char* source = std::getenv("AAM_SOURCE_DIR");
  if (!source || !*source) GTEST_SKIP() << "AAM_SOURCE_DIR is not set (run through meson test)";
  const fs::path seed = fs::path(source) / "tests" / "fuzz" / "corpus" / "model" / "tiny.aam";
  ExpectSameModel(*MakeModelData(1, 1, Predictor::kRegression), internal::DataOf(Model::Load(seed.string())));
}

// Writes the seed corpus of fuzz_model when AAM_FUZZ_SEED_DIR is set
// (tools/run-fuzzers.sh does; the committed seed came from here).
TEST(ModelIo, WritesAFuzzSeedWhenAsked) {
  const char* dir = std::getenv("AAM_FUZZ_SEED_DIR");
  if (!dir || !*dir) GTEST_SKIP() << "AAM_FUZZ_SEED_DIR is not set";
  std::shared_ptr<ModelData> d = MakeModelData(1, 1, Predictor::kRegression);
  const std::string path = (fs::path(dir) / "tiny.aam").string();
  internal::Freeze(*d).Save(path);
  ExpectSameModel(*d, internal::DataOf(Model::Load(path)));
}

}  // namespace
}  // namespace aam
