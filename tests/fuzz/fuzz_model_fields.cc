// Structure-aware libFuzzer target for Model::Load and the per-frame code.
//
// Byte-level mutation of a model file rarely gets past the parser (a
// changed count misaligns every field after it) and never past the
// checksum. This target's custom mutator parses the file into its fields
// (the layout documented in libaam/src/model_io.cc), changes one field's
// value (extremes, NaN, infinities, negatives, values just outside a
// range) or one array's size (consistently with its count, so the rest
// still parses), and writes the file back with its payload length and
// checksum recomputed: every input reaches the validator. A model Load
// accepts is then fitted to a small synthetic image (the fitter from a box
// inside and one across the border, the project-out stage, the
// initialiser), so a bad model the validator let through crashes under
// ASan/UBSan here.
//
// AAM_FUZZ_WRITE_SEED=DIR writes the seed (a small valid model built in
// LLVMFuzzerInitialize) to DIR/seed.aam and exits; tools/run-fuzzers.sh
// seeds the corpus so.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "aam/error.h"
#include "aam/fitter.h"
#include "aam/initialiser.h"
#include "aam/model.h"
#include "fuzz_util.h"
#include "model_data.h"
#include "piecewise_affine_warp.h"

extern "C" size_t LLVMFuzzerMutate(uint8_t* data, size_t size, size_t max_size);

namespace {

constexpr char kMagic[8] = {'A', 'A', 'M', 'M', 'O', 'D', 'E', 'L'};
constexpr uint32_t kVersion = 3;
constexpr size_t kHeaderBytes = 20, kChecksumBytes = 8;
constexpr int kMaxLevels = 8;

void PutU64(uint8_t* at, uint64_t v) {
  for (int i = 0; i < 8; ++i) at[i] = static_cast<uint8_t>(v >> (8 * i));
}

uint64_t GetU64(const uint8_t* at) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<uint64_t>(at[i]) << (8 * i);
  return v;
}

// Sets the header's payload length and the trailing checksum to match.
void FixHeaderAndChecksum(uint8_t* data, size_t size) {
  if (size < kHeaderBytes + kChecksumBytes) return;
  PutU64(data + 12, size - kHeaderBytes - kChecksumBytes);
  PutU64(data + size - kChecksumBytes, aam::internal::ModelFileChecksum(data, size - kChecksumBytes));
}

// ---- the file as fields ----------------------------------------------

enum class Type : uint8_t { kI32, kF32, kF64, kU64, kU8 };

size_t ElementBytes(Type t) {
  if (t == Type::kU8) return 1;
  return t == Type::kI32 || t == Type::kF32 ? 4 : 8;
}

enum class Shape : uint8_t { kScalar, kVector, kMatrix };

struct Spec {
  Type type;
  Shape shape;
  size_t group;  // elements per counted entry (topology 4, triangles 3)
};

// Model-level fields up to and including the level count, then per level.
constexpr Spec kI32{Type::kI32, Shape::kScalar, 1}, kF64{Type::kF64, Shape::kScalar, 1};
const std::vector<Spec> kModelSpec = {
    kI32, kI32, kI32,                       // num_points channels num_samples
    {Type::kI32, Shape::kVector, 4},        // topology
    {Type::kI32, Shape::kVector, 3},        // triangles
    {Type::kF64, Shape::kVector, 1},        // shape mean
    {Type::kF64, Shape::kMatrix, 1},        // shape modes
    {Type::kF64, Shape::kVector, 1},        // shape eigenvalues
    kF64, kF64, kF64,                       // total_variance ws mean_size
    kI32,                                   // predictor
    {Type::kU8, Shape::kVector, 1},         // class name
    {Type::kU64, Shape::kScalar, 1},        // level count
};
const std::vector<Spec> kLevelSpec = {
    kF64, kF64, kF64,                       // ref_scale ref_offset
    kI32, kI32,                             // width height
    {Type::kF64, Shape::kMatrix, 1},        // vertices
    {Type::kI32, Shape::kVector, 1},        // pixel_x
    {Type::kI32, Shape::kVector, 1},        // pixel_y
    {Type::kF32, Shape::kVector, 1},        // barycentric
    {Type::kI32, Shape::kVector, 1},        // triangle_begin
    {Type::kF32, Shape::kVector, 1},        // texture_mean
    {Type::kF32, Shape::kMatrix, 1},        // texture_modes
    {Type::kF64, Shape::kVector, 1},        // texture_eigenvalues
    kF64,                                   // texture_total_variance
    {Type::kF64, Shape::kMatrix, 1},        // combined_modes
    {Type::kF64, Shape::kVector, 1},        // combined_eigenvalues
    kF64,                                   // combined_total_variance
    {Type::kF64, Shape::kMatrix, 1},        // shape_from_params
    {Type::kF32, Shape::kMatrix, 1},        // texture_from_params
    {Type::kF32, Shape::kMatrix, 1},        // predictor
    kF64, kF64, kF64, kF64,                 // threshold, convergence ranges
};

struct Field {
  Spec spec;
  uint64_t rows = 1, cols = 1;  // vector: rows = count; scalar: 1 x 1
  std::string data;             // the elements' bytes
  size_t elements() const { return data.size() / ElementBytes(spec.type); }
};

struct ParsedModel {
  std::vector<Field> model;                // kModelSpec
  std::vector<std::vector<Field>> levels;  // kLevelSpec each
};

class Cursor {
 public:
  Cursor(const uint8_t* data, size_t size) : data_(data), size_(size) {}
  bool Take(size_t n, std::string* out) {
    if (n > size_ - pos_) return false;
    out->assign(reinterpret_cast<const char*>(data_ + pos_), n);
    pos_ += n;
    return true;
  }
  bool U64(uint64_t* v) {
    if (8 > size_ - pos_) return false;
    *v = GetU64(data_ + pos_);
    pos_ += 8;
    return true;
  }
  bool done() const { return pos_ == size_; }

 private:
  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
};

bool ParseField(Cursor& c, const Spec& spec, Field* f) {
  f->spec = spec;
  const size_t e = ElementBytes(spec.type);
  if (spec.shape == Shape::kVector && !c.U64(&f->rows)) return false;
  if (spec.shape == Shape::kMatrix && !(c.U64(&f->rows) && c.U64(&f->cols))) return false;
  const uint64_t limit = uint64_t{1} << 24;
  if (f->rows > limit || f->cols > limit || f->rows * f->cols * spec.group > limit) return false;
  return c.Take(static_cast<size_t>(f->rows * f->cols * spec.group) * e, &f->data);
}

std::optional<ParsedModel> Parse(const uint8_t* data, size_t size) {
  if (size < kHeaderBytes + kChecksumBytes || std::memcmp(data, kMagic, 8) != 0) return std::nullopt;
  Cursor c(data + kHeaderBytes, size - kHeaderBytes - kChecksumBytes);
  ParsedModel p;
  for (const Spec& s : kModelSpec) {
    Field f;
    if (!ParseField(c, s, &f)) return std::nullopt;
    p.model.push_back(std::move(f));
  }
  const uint64_t levels = GetU64(reinterpret_cast<const uint8_t*>(p.model.back().data.data()));
  if (levels > kMaxLevels) return std::nullopt;
  for (uint64_t l = 0; l < levels; ++l) {
    std::vector<Field> level;
    for (const Spec& s : kLevelSpec) {
      Field f;
      if (!ParseField(c, s, &f)) return std::nullopt;
      level.push_back(std::move(f));
    }
    p.levels.push_back(std::move(level));
  }
  if (!c.done()) return std::nullopt;
  return p;
}

void AppendU64(std::string& out, uint64_t v) {
  uint8_t b[8];
  PutU64(b, v);
  out.append(reinterpret_cast<const char*>(b), 8);
}

void AppendField(std::string& out, const Field& f) {
  if (f.spec.shape == Shape::kVector) AppendU64(out, f.rows);
  if (f.spec.shape == Shape::kMatrix) {
    AppendU64(out, f.rows);
    AppendU64(out, f.cols);
  }
  out += f.data;
}

std::string Serialize(ParsedModel& p) {
  std::string out(kMagic, 8);
  const uint32_t v = kVersion;
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>(v >> (8 * i)));
  AppendU64(out, 0);
  std::string count;
  AppendU64(count, p.levels.size());
  p.model.back().data = count;  // the level count always matches the levels
  for (const Field& f : p.model) AppendField(out, f);
  for (const std::vector<Field>& level : p.levels)
    for (const Field& f : level) AppendField(out, f);
  AppendU64(out, 0);
  FixHeaderAndChecksum(reinterpret_cast<uint8_t*>(out.data()), out.size());
  return out;
}

// ---- mutations ---------------------------------------------------------

template <typename T>
T LoadElement(const std::string& data, size_t i) {
  T v;
  std::memcpy(&v, data.data() + i * sizeof(T), sizeof(T));
  return v;
}

template <typename T>
void StoreElement(std::string& data, size_t i, T v) {
  std::memcpy(data.data() + i * sizeof(T), &v, sizeof(T));
}

double SpecialReal(double old, std::mt19937& rng) {
  const double kChoices[] = {0.0,  -0.0, 1.0,  -1.0, 0.5,   3.0,   1e6,   -1e6, 1e30, -1e30, 1e300,
                             -1e-7, 1 + 1e-6, 1 + 1e-5, std::numeric_limits<double>::quiet_NaN(),
                             std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                             std::numeric_limits<double>::denorm_min(), std::numeric_limits<double>::max()};
  switch (rng() % 4) {
    case 0: return -old;
    case 1: return old * (rng() % 2 ? 2.0 : 1e3);
    case 2: return old + (rng() % 2 ? 1e-3 : -1e-3);
    default: return kChoices[rng() % std::size(kChoices)];
  }
}

int64_t SpecialInteger(int64_t old, int64_t hint, std::mt19937& rng) {
  const int64_t kChoices[] = {0, 1, -1, 2, 3, 255, 65536, 1 << 20, std::numeric_limits<int32_t>::max(),
                              std::numeric_limits<int32_t>::min()};
  switch (rng() % 4) {
    case 0: return old + (rng() % 2 ? 1 : -1);
    case 1: return hint + static_cast<int64_t>(rng() % 3) - 1;
    case 2: return old * 2;
    default: return kChoices[rng() % std::size(kChoices)];
  }
}

// Sets element `i` of `f` to a value chosen for its type.
void MutateElement(Field& f, size_t i, int64_t hint, std::mt19937& rng) {
  switch (f.spec.type) {
    case Type::kF32: StoreElement<float>(f.data, i, static_cast<float>(SpecialReal(LoadElement<float>(f.data, i), rng))); break;
    case Type::kF64: StoreElement<double>(f.data, i, SpecialReal(LoadElement<double>(f.data, i), rng)); break;
    case Type::kI32:
      StoreElement<int32_t>(f.data, i, static_cast<int32_t>(SpecialInteger(LoadElement<int32_t>(f.data, i), hint, rng)));
      break;
    case Type::kU8: {
      const char kBytes[] = {'\0', ' ', '"', '\\', '/', '-', '0', 'a', 'Z', '\x7f', '\xc3', '\xff'};
      f.data[i] = kBytes[rng() % std::size(kBytes)];
      break;
    }
    case Type::kU64: StoreElement<uint64_t>(f.data, i, static_cast<uint64_t>(SpecialInteger(0, hint, rng))); break;
  }
}

// Resizes an array field to `rows` x `cols` entries, repeating its old
// elements (or zeros) to fill.
void Resize(Field& f, uint64_t rows, uint64_t cols) {
  const size_t e = ElementBytes(f.spec.type) * f.spec.group;
  const size_t n = static_cast<size_t>(rows * cols);
  std::string data(n * e, '\0');
  if (!f.data.empty())
    for (size_t i = 0; i < data.size(); ++i) data[i] = f.data[i % f.data.size()];
  f.rows = rows;
  f.cols = cols;
  f.data = std::move(data);
}

// Sizes present in the model: the likeliest values for a consistent-looking
// but wrong size or index.
std::vector<int64_t> SizeHints(const ParsedModel& p) {
  std::vector<int64_t> hints = {static_cast<int64_t>(p.levels.size())};
  auto add = [&](const Field& f) {
    if (f.spec.shape == Shape::kScalar && f.spec.type == Type::kI32) hints.push_back(LoadElement<int32_t>(f.data, 0));
    if (f.spec.shape != Shape::kScalar) {
      hints.push_back(static_cast<int64_t>(f.rows));
      hints.push_back(static_cast<int64_t>(f.cols));
    }
  };
  for (const Field& f : p.model) add(f);
  for (const auto& level : p.levels)
    for (const Field& f : level) add(f);
  return hints;
}

void MutateParsed(ParsedModel& p, std::mt19937& rng) {
  std::vector<Field*> fields;
  for (size_t i = 0; i + 1 < p.model.size(); ++i) fields.push_back(&p.model[i]);  // not the level count
  for (auto& level : p.levels)
    for (Field& f : level) fields.push_back(&f);
  const std::vector<int64_t> hints = SizeHints(p);
  const int64_t hint = hints[rng() % hints.size()];
  const unsigned op = rng() % 100;
  if (op < 8 && !p.levels.empty()) {
    // A level more (a copy) or fewer.
    const size_t l = rng() % p.levels.size();
    if (rng() % 2 && p.levels.size() < kMaxLevels) p.levels.insert(p.levels.begin() + static_cast<long>(l), p.levels[l]);
    else p.levels.erase(p.levels.begin() + static_cast<long>(l));
    return;
  }
  Field& f = *fields[rng() % fields.size()];
  if (op < 30 && f.spec.shape != Shape::kScalar) {
    const uint64_t n = f.rows;
    const uint64_t choices[] = {0, 1, n > 0 ? n - 1 : 0, n + 1, 2 * n, n / 2, static_cast<uint64_t>(std::max<int64_t>(0, hint))};
    const uint64_t size = std::min<uint64_t>(choices[rng() % std::size(choices)], 4096);
    if (f.spec.shape == Shape::kMatrix && rng() % 2) Resize(f, f.rows, std::min<uint64_t>(size, 4096));
    else Resize(f, size, f.cols);
    return;
  }
  if (f.elements() == 0) return;
  if (op < 40) {
    // Every k-th element at once (the probe's "every second weight").
    const size_t k = 1 + rng() % 3;
    const size_t start = rng() % k;
    for (size_t i = start; i < f.elements(); i += k) MutateElement(f, i, hint, rng);
    return;
  }
  MutateElement(f, rng() % f.elements(), hint, rng);
}

// ---- the seed: a small model that Load accepts --------------------------

std::string g_seed;

std::shared_ptr<aam::internal::ModelData> SeedModel() {
  using aam::internal::LevelModel;
  std::mt19937 rng(7);
  std::normal_distribution<double> normal(0, 1);
  auto d = std::make_shared<aam::internal::ModelData>();
  constexpr int n = 5, ts = 2, tg = 2, p = 3;
  d->num_points = n;
  d->num_samples = 4;
  d->triangles = {{0, 1, 2}, {0, 2, 3}, {0, 3, 4}};
  // A pentagon of RMS radius 1 around the origin.
  d->shape.mean.resize(2 * n);
  for (int i = 0; i < n; ++i) {
    const double a = 2 * 3.14159265358979 * i / n;
    d->shape.mean(2 * i) = std::cos(a);
    d->shape.mean(2 * i + 1) = std::sin(a);
  }
  d->shape.modes = Eigen::MatrixXd::Zero(2 * n, ts);
  d->shape.modes(0, 0) = d->shape.modes(3, 1) = 1;
  d->shape.eigenvalues = Eigen::Vector2d(0.01, 0.004);
  d->shape.total_variance = 0.015;
  d->ws = 1;
  d->mean_size = 12;
  for (int level = 0; level < 2; ++level) {
    LevelModel l;
    l.ref_scale = 4.0 / (1 << level);
    l.ref_offset = Eigen::Vector2d::Constant(l.ref_scale + 1);
    const int side = static_cast<int>(std::ceil(2 * l.ref_scale)) + 3;
    const Eigen::Matrix2Xd vertices =
        (l.ref_scale * Eigen::Map<const Eigen::Matrix2Xd>(d->shape.mean.data(), 2, n)).colwise() + l.ref_offset;
    l.warp = aam::internal::BuildWarpTable(vertices, d->triangles, side, side);
    const int m = l.warp.num_pixels();
    auto fill = [&](auto& matrix, double scale) {
      for (Eigen::Index i = 0; i < matrix.size(); ++i)
        matrix.data()[i] = static_cast<typename std::decay_t<decltype(matrix)>::Scalar>(scale * normal(rng));
    };
    l.texture_mean.resize(m);
    fill(l.texture_mean, 1);
    l.texture_modes.resize(m, tg);
    fill(l.texture_modes, 1 / std::sqrt(static_cast<double>(m)));
    l.texture_eigenvalues = Eigen::Vector2d(2, 1);
    l.texture_total_variance = 4;
    l.combined_modes.resize(ts + tg, p);
    fill(l.combined_modes, 0.5);
    l.combined_eigenvalues = Eigen::Vector3d(3, 1, 0.5);
    l.combined_total_variance = 5;
    l.shape_from_params.resize(2 * n, p);
    fill(l.shape_from_params, 0.05);
    l.texture_from_params.resize(m, p);
    fill(l.texture_from_params, 0.1);
    l.predictor.resize(4 + p, m);
    fill(l.predictor, 0.01);
    l.error_threshold = 0.5;
    d->levels.push_back(std::move(l));
  }
  return d;
}

// ---- the per-frame code on an accepted model ----------------------------

cv::Mat TestImage() {
  cv::Mat image(48, 64, CV_8UC3);
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x)
      image.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<uchar>(4 * x), static_cast<uchar>(5 * y),
                                            static_cast<uchar>((x * y) % 251));
  return image;
}

void Exercise(const aam::Model& model) {
  static const cv::Mat image = TestImage();
  for (int level = 0; level < model.num_levels(); ++level) {
    const Eigen::VectorXd c = Eigen::VectorXd::Zero(model.num_params(level));
    (void)model.ShapeInstance(level, c);
    (void)model.RenderInstance(level, c);
  }
  (void)model.Summary();
  aam::ImagePyramid pyramid;
  pyramid.Build(image, model.num_levels(), model.channels());
  aam::FitOptions fo;
  fo.max_iterations = 4;
  fo.refine_iterations = 2;
  const aam::Fitter fitter(model, fo);
  aam::FitWorkspace ws;
  aam::FitResult r;
  // A box inside the image, and one across its top-left corner.
  for (const aam::Box& box : {aam::Box{16, 12, 32, 24}, aam::Box{-20, -15, 40, 30}}) {
    try {
      fitter.Fit(pyramid, aam::StartFromBox(model, box), ws, &r);
    } catch (const aam::Error&) {
    }
  }
  aam::SearchArea area;
  area.region = aam::Box{8, 6, 48, 36};
  aam::InitOptions io;
  io.max_configurations = 64;
  io.transient_iterations = 1;
  io.final_iterations = 2;
  io.candidates = 2;
  try {
    (void)aam::Initialiser(model, io, fo).Detect(pyramid, area);
    (void)aam::Initialiser(model, io, fo).Detect(pyramid);  // whole frame, bounded parts
  } catch (const aam::Error&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  const char* path = "/tmp/fuzz_model_fields_seed.aam";
  const char* dir = std::getenv("AAM_FUZZ_WRITE_SEED");
  const std::string out = dir && *dir ? std::string(dir) + "/seed.aam" : std::string(path);
  aam::internal::Freeze(*SeedModel()).Save(out);
  std::ifstream in(out, std::ios::binary);
  g_seed.assign(std::istreambuf_iterator<char>(in), {});
  if (dir && *dir) {
    std::printf("fuzz_model_fields: wrote %s (%zu bytes)\n", out.c_str(), g_seed.size());
    std::exit(0);
  }
  std::remove(path);
  return 0;
}

extern "C" size_t LLVMFuzzerCustomMutator(uint8_t* data, size_t size, size_t max_size, unsigned int seed) {
  std::mt19937 rng(seed);
  std::optional<ParsedModel> parsed = Parse(data, size);
  if (!parsed) {
    // Not a model in this layout: usually start again from the seed; now
    // and then a plain byte mutation with the header and checksum fixed,
    // which still reaches the parser.
    if (rng() % 4 != 0 && g_seed.size() <= max_size) {
      std::memcpy(data, g_seed.data(), g_seed.size());
      return g_seed.size();
    }
    const size_t n = LLVMFuzzerMutate(data, size, max_size);
    FixHeaderAndChecksum(data, n);
    return n;
  }
  ParsedModel original = *parsed;
  for (int attempt = 0; attempt < 4; ++attempt) {
    ParsedModel p = original;
    const int mutations = 1 + static_cast<int>(rng() % 3 == 0);
    for (int k = 0; k < mutations; ++k) MutateParsed(p, rng);
    const std::string bytes = Serialize(p);
    if (bytes.size() <= max_size) {
      std::memcpy(data, bytes.data(), bytes.size());
      return bytes.size();
    }
  }
  return size;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static aam::fuzz::InputFile file("fuzz_model_fields");
  try {
    Exercise(aam::Model::Load(file.Write(data, size)));
  } catch (const aam::Error&) {
  }
  return 0;
}
