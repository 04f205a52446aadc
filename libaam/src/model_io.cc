// The model file: Model::Save and Model::Load.
//
// Layout (all integers and floats little-endian, IEEE 754):
//   "AAMMODEL"  uint32 version (= 3)  uint64 payload length in bytes
//   payload: every field of internal::ModelData in declaration order
//   uint64 FNV-1a of every byte before it (header and payload)
// (Version 1 had no payload length: a reader had to read the whole file
// before it could tell a model from 2 GB of zeros behind a model's magic.
// Version 2 had no class name; it is still read, as kDefaultModelName.)
// A string is a uint64 byte count then the bytes (no terminator).
// In the payload a vector is a uint64 count then its elements, a matrix is
// uint64 rows, uint64 cols, then rows*cols elements in column-major order
// (Eigen's own), an int is int32 and a bool-like enum is int32.
//
// Load trusts nothing: the header is read on its own and the file's size
// checked against the payload length it declares before anything else is
// read; sizes are checked against the bytes left before any allocation; and
// the parsed model is validated field by field against every invariant the
// per-frame code indexes by (model_data.h), so that the fitter can index
// its tables without checks of its own.
#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <tuple>
#include <type_traits>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include "aam/error.h"
#include "aam/model.h"
#include "model_data.h"
#include "piecewise_affine_warp.h"

namespace aam {
namespace {

using internal::LevelModel;
using internal::ModelData;
using internal::ShapeModel;
using internal::WarpTable;

constexpr char kMagic[8] = {'A', 'A', 'M', 'M', 'O', 'D', 'E', 'L'};
constexpr uint32_t kFormatVersion = 3;
constexpr uint32_t kOldestReadableVersion = 2;  // no class name
constexpr size_t kHeaderBytes = sizeof(kMagic) + sizeof(uint32_t) + sizeof(uint64_t);
constexpr size_t kChecksumBytes = sizeof(uint64_t);
// A colour model of a 300 000-pixel reference frame with 100 texture and
// 50 combined modes is about 0.5 GiB; twice that is more than any useful
// model, and keeps a hostile header from making Load read gigabytes.
constexpr uint64_t kMaxPayloadBytes = uint64_t{1} << 30;
constexpr const char* kMaxPayloadText = "1 GiB";

constexpr int kMinPoints = 2, kMaxPoints = 100000;
constexpr int kMaxLevels = 8;
constexpr int kMaxReferenceSide = 1 << 16;
// 4096 x 4096: the reference frame is about the object's size (at most
// 8 x its RMS radius, BuildOptions::reference_scale); the bound keeps
// RenderInstance and per-level buffers from allocating gigabytes.
constexpr int64_t kMaxReferencePixels = int64_t{1} << 24;
// The builder refuses objects below 2 px RMS radius (CheckTrainingSet); the
// initialiser divides by and takes logarithms of scales made from it.
constexpr double kMinMeanSize = 1.0;
// An object of a million pixels' RMS radius is far beyond any frame; the
// initialiser multiplies mean_size by its scale range, which must stay finite.
constexpr double kMaxMeanSize = 1e6;
// The mean shape is Procrustes-normalised (RMS radius about 1); a bounding
// box thinner than this in x or y is degenerate, and the fitter divides by
// its sides to place a box.
constexpr double kMinMeanExtent = 1e-3;
// ... and one wider than this is not normalised (its extent may even
// overflow to inf), which would make every scale taken from a box zero.
constexpr double kMaxMeanExtent = 1e3;


// Unsigned integer of the same width as T, for byte-order handling.
template <typename T>
using Bits = std::conditional_t<sizeof(T) == 8, uint64_t, uint32_t>;

class Writer {
 public:
  template <typename T>
  void Put(T value) {
    static_assert(std::is_arithmetic_v<T> && (sizeof(T) == 4 || sizeof(T) == 8));
    Bits<T> bits = std::bit_cast<Bits<T>>(value);
    for (size_t i = 0; i < sizeof(T); ++i) bytes_.push_back(static_cast<char>(bits >> (8 * i)));
  }

  template <typename T>
  void PutArray(const T* data, size_t n) {
    if constexpr (std::endian::native == std::endian::little) {
      bytes_.append(reinterpret_cast<const char*>(data), n * sizeof(T));
    } else {
      for (size_t i = 0; i < n; ++i) Put(data[i]);
    }
  }

  template <typename T>
  void PutVector(const std::vector<T>& v) {
    Put<uint64_t>(v.size());
    PutArray(v.data(), v.size());
  }

  template <typename Scalar>
  void PutVector(const Eigen::Matrix<Scalar, Eigen::Dynamic, 1>& v) {
    Put<uint64_t>(static_cast<uint64_t>(v.size()));
    PutArray(v.data(), static_cast<size_t>(v.size()));
  }

  template <typename Scalar, int Rows>
  void PutMatrix(const Eigen::Matrix<Scalar, Rows, Eigen::Dynamic>& m) {
    Put<uint64_t>(static_cast<uint64_t>(m.rows()));
    Put<uint64_t>(static_cast<uint64_t>(m.cols()));
    PutArray(m.data(), static_cast<size_t>(m.size()));
  }

  std::string& bytes() { return bytes_; }

 private:
  std::string bytes_;
};

// A bounds-checked cursor over the payload; every failure names the file.
class Reader {
 public:
  Reader(const std::string& path, const unsigned char* data, size_t size)
      : path_(path), data_(data), size_(size) {}

  [[noreturn]] void Fail(const std::string& what) const { throw Error(path_ + ": " + what); }

  size_t remaining() const { return size_ - pos_; }
  size_t position() const { return pos_; }

  template <typename T>
  T Get(const char* what) {
    static_assert(std::is_arithmetic_v<T> && (sizeof(T) == 4 || sizeof(T) == 8));
    Need(sizeof(T), what);
    Bits<T> bits = 0;
    for (size_t i = 0; i < sizeof(T); ++i) bits |= static_cast<Bits<T>>(data_[pos_ + i]) << (8 * i);
    pos_ += sizeof(T);
    return std::bit_cast<T>(bits);
  }

  int GetInt(const char* what) { return Get<int32_t>(what); }

  std::string GetString(const std::string& what) {
    const size_t n = GetCount(1, what);
    std::string out(reinterpret_cast<const char*>(data_ + pos_), n);
    pos_ += n;
    return out;
  }

  // A count of elements of `element_size` bytes that must fit in what is
  // left, checked before the caller allocates anything.
  size_t GetCount(size_t element_size, const std::string& what) {
    uint64_t n = Get<uint64_t>(what.c_str());
    if (n > remaining() / element_size)
      Fail(what + " claims " + std::to_string(n) + " elements but only " + std::to_string(remaining()) +
           " bytes remain (truncated or corrupt file)");
    return static_cast<size_t>(n);
  }

  template <typename T>
  void GetArray(T* out, size_t n, const std::string& what) {
    Need(n * sizeof(T), what.c_str());
    if constexpr (std::endian::native == std::endian::little) {
      if (n) std::memcpy(out, data_ + pos_, n * sizeof(T));
      pos_ += n * sizeof(T);
    } else {
      for (size_t i = 0; i < n; ++i) out[i] = Get<T>(what.c_str());
    }
  }

  template <typename T>
  std::vector<T> GetStdVector(const std::string& what) {
    std::vector<T> v(GetCount(sizeof(T), what));
    GetArray(v.data(), v.size(), what);
    return v;
  }

  template <typename Scalar>
  Eigen::Matrix<Scalar, Eigen::Dynamic, 1> GetVector(const std::string& what) {
    Eigen::Matrix<Scalar, Eigen::Dynamic, 1> v(static_cast<Eigen::Index>(GetCount(sizeof(Scalar), what)));
    GetArray(v.data(), static_cast<size_t>(v.size()), what);
    return v;
  }

  template <typename Scalar, int Rows = Eigen::Dynamic>
  Eigen::Matrix<Scalar, Rows, Eigen::Dynamic> GetMatrix(const std::string& what) {
    uint64_t rows = Get<uint64_t>((what + " rows").c_str());
    uint64_t cols = Get<uint64_t>((what + " cols").c_str());
    if (Rows != Eigen::Dynamic && rows != static_cast<uint64_t>(Rows))
      Fail(what + " has " + std::to_string(rows) + " rows, expected " + std::to_string(Rows));
    const uint64_t max_elements = remaining() / sizeof(Scalar);
    if ((rows != 0 && cols > max_elements / rows) || (rows == 0 && cols > max_elements))
      Fail(what + " claims " + std::to_string(rows) + "x" + std::to_string(cols) + " elements but only " +
           std::to_string(remaining()) + " bytes remain (truncated or corrupt file)");
    Eigen::Matrix<Scalar, Rows, Eigen::Dynamic> m(static_cast<Eigen::Index>(rows),
                                                  static_cast<Eigen::Index>(cols));
    GetArray(m.data(), static_cast<size_t>(m.size()), what);
    return m;
  }

 private:
  void Need(size_t n, const char* what) const {
    if (n > remaining())
      Fail(std::string("truncated: ") + what + " needs " + std::to_string(n) + " bytes at offset " +
           std::to_string(kHeaderBytes + pos_) + ", " + std::to_string(remaining()) + " left");
  }

  const std::string& path_;
  const unsigned char* data_;
  size_t size_;
  size_t pos_ = 0;
};

int32_t PredictorCode(Predictor p) { return p == Predictor::kJacobian ? 1 : 0; }

// ---- serialisation -------------------------------------------------------

void WriteLevel(Writer& w, const LevelModel& l) {
  w.Put(l.ref_scale);
  w.Put(l.ref_offset.x());
  w.Put(l.ref_offset.y());
  w.Put<int32_t>(l.warp.width);
  w.Put<int32_t>(l.warp.height);
  w.PutMatrix(l.warp.vertices);
  w.PutVector(l.warp.pixel_x);
  w.PutVector(l.warp.pixel_y);
  w.PutVector(l.warp.barycentric);
  w.PutVector(l.warp.triangle_begin);
  w.PutVector(l.texture_mean);
  w.PutMatrix(l.texture_modes);
  w.PutVector(l.texture_eigenvalues);
  w.Put(l.texture_total_variance);
  w.PutMatrix(l.combined_modes);
  w.PutVector(l.combined_eigenvalues);
  w.Put(l.combined_total_variance);
  w.PutMatrix(l.shape_from_params);
  w.PutMatrix(l.texture_from_params);
  w.PutMatrix(l.predictor);
  w.Put(l.error_threshold);
  w.Put(l.convergence_translation);
  w.Put(l.convergence_scale);
  w.Put(l.convergence_rotation);
}

std::string Serialize(const ModelData& d) {
  Writer w;
  w.bytes().append(kMagic, sizeof(kMagic));
  w.Put(kFormatVersion);
  w.Put<uint64_t>(0);  // payload length, patched below
  w.Put<int32_t>(d.num_points);
  w.Put<int32_t>(d.channels);
  w.Put<int32_t>(d.num_samples);
  w.Put<uint64_t>(d.topology.size());
  for (const LandmarkInfo& t : d.topology) {
    w.Put<int32_t>(t.path);
    w.Put<int32_t>(t.flags);
    w.Put<int32_t>(t.connects_from);
    w.Put<int32_t>(t.connects_to);
  }
  w.Put<uint64_t>(d.triangles.size());
  for (const std::array<int, 3>& t : d.triangles)
    for (int v : t) w.Put<int32_t>(v);
  w.PutVector(d.shape.mean);
  w.PutMatrix(d.shape.modes);
  w.PutVector(d.shape.eigenvalues);
  w.Put(d.shape.total_variance);
  w.Put(d.ws);
  w.Put(d.mean_size);
  w.Put(PredictorCode(d.predictor));
  w.Put<uint64_t>(d.name.size());
  w.bytes().append(d.name);
  w.Put<uint64_t>(d.levels.size());
  for (const LevelModel& l : d.levels) WriteLevel(w, l);
  std::string& bytes = w.bytes();
  const uint64_t payload = bytes.size() - kHeaderBytes;
  for (size_t i = 0; i < sizeof(uint64_t); ++i)
    bytes[sizeof(kMagic) + sizeof(uint32_t) + i] = static_cast<char>(payload >> (8 * i));
  w.Put(internal::ModelFileChecksum(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size()));
  return std::move(bytes);
}

// ---- parsing -------------------------------------------------------------

LevelModel ReadLevel(Reader& r, const std::string& name) {
  LevelModel l;
  l.ref_scale = r.Get<double>("ref_scale");
  l.ref_offset.x() = r.Get<double>("ref_offset");
  l.ref_offset.y() = r.Get<double>("ref_offset");
  l.warp.width = r.GetInt("warp width");
  l.warp.height = r.GetInt("warp height");
  l.warp.vertices = r.GetMatrix<double, 2>(name + " warp vertices");
  l.warp.pixel_x = r.GetStdVector<int32_t>(name + " warp pixel_x");
  l.warp.pixel_y = r.GetStdVector<int32_t>(name + " warp pixel_y");
  l.warp.barycentric = r.GetStdVector<float>(name + " warp barycentric");
  l.warp.triangle_begin = r.GetStdVector<int32_t>(name + " warp triangle_begin");
  internal::FinishWarpTable(l.warp);
  l.texture_mean = r.GetVector<float>(name + " texture_mean");
  l.texture_modes = r.GetMatrix<float>(name + " texture_modes");
  l.texture_eigenvalues = r.GetVector<double>(name + " texture_eigenvalues");
  l.texture_total_variance = r.Get<double>("texture_total_variance");
  l.combined_modes = r.GetMatrix<double>(name + " combined_modes");
  l.combined_eigenvalues = r.GetVector<double>(name + " combined_eigenvalues");
  l.combined_total_variance = r.Get<double>("combined_total_variance");
  l.shape_from_params = r.GetMatrix<double>(name + " shape_from_params");
  l.texture_from_params = r.GetMatrix<float>(name + " texture_from_params");
  l.predictor = r.GetMatrix<float>(name + " predictor");
  l.error_threshold = r.Get<double>("error_threshold");
  l.convergence_translation = r.Get<double>("convergence_translation");
  l.convergence_scale = r.Get<double>("convergence_scale");
  l.convergence_rotation = r.Get<double>("convergence_rotation");
  return l;
}

ModelData Parse(Reader& r, uint32_t version) {
  ModelData d;
  d.num_points = r.GetInt("num_points");
  d.channels = r.GetInt("channels");
  d.num_samples = r.GetInt("num_samples");
  // Point and level counts are checked early so that a corrupt count fails
  // with its own name rather than as a truncation further on.
  if (d.num_points < kMinPoints || d.num_points > kMaxPoints)
    r.Fail("num_points " + std::to_string(d.num_points) + " is outside [" + std::to_string(kMinPoints) +
           ", " + std::to_string(kMaxPoints) + "]");
  d.topology.resize(r.GetCount(4 * sizeof(int32_t), "topology"));
  for (LandmarkInfo& t : d.topology) {
    t.path = r.GetInt("topology");
    t.flags = r.GetInt("topology");
    t.connects_from = r.GetInt("topology");
    t.connects_to = r.GetInt("topology");
  }
  d.triangles.resize(r.GetCount(3 * sizeof(int32_t), "triangles"));
  for (std::array<int, 3>& t : d.triangles)
    for (int& v : t) v = r.GetInt("triangles");
  d.shape.mean = r.GetVector<double>("shape mean");
  d.shape.modes = r.GetMatrix<double>("shape modes");
  d.shape.eigenvalues = r.GetVector<double>("shape eigenvalues");
  d.shape.total_variance = r.Get<double>("shape total_variance");
  d.ws = r.Get<double>("ws");
  d.mean_size = r.Get<double>("mean_size");
  const int32_t predictor = r.GetInt("predictor");
  if (predictor != 0 && predictor != 1) r.Fail("unknown predictor code " + std::to_string(predictor));
  d.predictor = predictor == 1 ? Predictor::kJacobian : Predictor::kRegression;
  if (version >= 3) d.name = r.GetString("class name");
  const uint64_t num_levels = r.Get<uint64_t>("level count");
  if (num_levels < 1 || num_levels > static_cast<uint64_t>(kMaxLevels))
    r.Fail("level count " + std::to_string(num_levels) + " is outside [1, " + std::to_string(kMaxLevels) + "]");
  for (uint64_t i = 0; i < num_levels; ++i) d.levels.push_back(ReadLevel(r, "level " + std::to_string(i)));
  if (r.remaining() != 0)
    r.Fail(std::to_string(r.remaining()) + " unexpected bytes after the last level");
  return d;
}

// ---- validation ----------------------------------------------------------

// Collects the consistency rules in one place; throws "<file>: <rule>".
class Validator {
 public:
  explicit Validator(const std::string& path) : path_(path) {}

  [[noreturn]] void Fail(const std::string& what) const { throw Error(path_ + ": " + what); }

  void Dims(const std::string& what, Eigen::Index rows, Eigen::Index cols, int64_t want_rows,
            int64_t want_cols) const {
    if (rows != want_rows || cols != want_cols)
      Fail(what + " is " + std::to_string(rows) + "x" + std::to_string(cols) + ", expected " +
           std::to_string(want_rows) + "x" + std::to_string(want_cols));
  }
  void Size(const std::string& what, size_t size, int64_t want) const {
    if (static_cast<int64_t>(size) != want)
      Fail(what + " has " + std::to_string(size) + " elements, expected " + std::to_string(want));
  }
  template <typename Derived>
  void Finite(const std::string& what, const Eigen::DenseBase<Derived>& m) const {
    if (!m.allFinite()) Fail(what + " holds a NaN or infinite value");
  }
  void NonNegative(const std::string& what, double v) const {
    if (!(std::isfinite(v) && v >= 0)) Fail(what + " = " + std::to_string(v) + " is not a finite value >= 0");
  }
  void Positive(const std::string& what, double v) const {
    if (!(std::isfinite(v) && v > 0)) Fail(what + " = " + std::to_string(v) + " is not a finite value > 0");
  }
  void InRange(const std::string& what, double v, double lo, double hi) const {
    if (!(v >= lo && v <= hi))
      Fail(what + " = " + Text(v) + " is outside [" + Text(lo) + ", " + Text(hi) + "]");
  }
  // Eigenvalues are variances: finite and >= 0 (the fitter takes their roots).
  void Variances(const std::string& what, const Eigen::VectorXd& eig) const {
    for (Eigen::Index i = 0; i < eig.size(); ++i)
      if (!(std::isfinite(eig(i)) && eig(i) >= 0))
        Fail(what + " " + std::to_string(i) + " is " + Text(eig(i)) + ", not a finite value >= 0");
  }
  // A mode count bounded by the dimension of the data it spans (a PCA of
  // d-dimensional data has at most d modes); also bounds the per-frame
  // buffers sized by it.
  void AtMost(const std::string& what, int64_t count, const std::string& bound_name, int64_t bound) const {
    if (count > bound)
      Fail(what + " " + std::to_string(count) + " exceeds " + bound_name + " " + std::to_string(bound));
  }

  static std::string Text(double v) {
    std::ostringstream out;
    out << v;
    return out.str();
  }

 private:
  const std::string& path_;
};

void ValidateLevel(const Validator& v, const ModelData& d, const LevelModel& l, const std::string& name) {
  const int64_t n = d.num_points;
  const int64_t num_triangles = static_cast<int64_t>(d.triangles.size());
  const WarpTable& w = l.warp;
  v.Positive(name + " ref_scale", l.ref_scale);
  v.Finite(name + " ref_offset", l.ref_offset);
  if (w.width < 1 || w.width > kMaxReferenceSide || w.height < 1 || w.height > kMaxReferenceSide)
    v.Fail(name + " reference frame " + std::to_string(w.width) + "x" + std::to_string(w.height) +
           " is outside [1, " + std::to_string(kMaxReferenceSide) + "]");
  if (int64_t{w.width} * w.height > kMaxReferencePixels)
    v.Fail(name + " reference frame " + std::to_string(w.width) + "x" + std::to_string(w.height) + " has more than " +
           std::to_string(kMaxReferencePixels) + " pixels");
  v.Dims(name + " warp vertices", w.vertices.rows(), w.vertices.cols(), 2, n);
  v.Finite(name + " warp vertices", w.vertices);

  const int64_t m = static_cast<int64_t>(w.pixel_x.size());
  if (m < 1) v.Fail(name + " warp has no pixels");
  // Each pixel centre belongs to one triangle at most (BuildWarpTable).
  if (m > int64_t{w.width} * w.height)
    v.Fail(name + " warp has " + std::to_string(m) + " pixels, more than its " + std::to_string(w.width) + "x" +
           std::to_string(w.height) + " reference frame holds");
  v.Size(name + " warp pixel_y", w.pixel_y.size(), m);
  v.Size(name + " warp barycentric", w.barycentric.size(), 3 * m);
  for (int64_t i = 0; i < m; ++i)
    if (w.pixel_x[i] < 0 || w.pixel_x[i] >= w.width || w.pixel_y[i] < 0 || w.pixel_y[i] >= w.height)
      v.Fail(name + " warp pixel " + std::to_string(i) + " (" + std::to_string(w.pixel_x[i]) + ", " +
             std::to_string(w.pixel_y[i]) + ") lies outside the " + std::to_string(w.width) + "x" +
             std::to_string(w.height) + " reference frame");
  for (float b : w.barycentric)
    if (!std::isfinite(b)) v.Fail(name + " warp barycentric holds a NaN or infinite value");
  // SampleTexture's fast path reads the 2x2 neighbourhood of every sample of
  // a triangle whose corners are inside the image, trusting the sample to
  // lie in the triangle: a convex combination, weights in [0, 1] summing
  // to 1. A weight of 3 reads outside the image.
  constexpr double kTol = internal::kBarycentricTolerance;
  for (size_t i = 0; i < w.barycentric.size(); ++i) {
    const double b = w.barycentric[i];
    if (!(b >= -kTol && b <= 1 + kTol))
      v.Fail(name + " warp barycentric weight " + std::to_string(i) + " is " + Validator::Text(b) +
             ", outside [0, 1]");
  }
  for (int64_t i = 0; i < m; ++i) {
    const double sum = static_cast<double>(w.barycentric[3 * i]) + w.barycentric[3 * i + 1] + w.barycentric[3 * i + 2];
    if (!(std::abs(sum - 1) <= kTol))
      v.Fail(name + " warp barycentric weights of sample " + std::to_string(i) + " sum to " + Validator::Text(sum) +
             ", not 1");
  }
  v.Size(name + " warp triangle_begin", w.triangle_begin.size(), num_triangles + 1);
  if (w.triangle_begin.front() != 0 || w.triangle_begin.back() != m)
    v.Fail(name + " warp triangle_begin must run from 0 to " + std::to_string(m));
  for (size_t i = 1; i < w.triangle_begin.size(); ++i)
    if (w.triangle_begin[i] < w.triangle_begin[i - 1]) v.Fail(name + " warp triangle_begin decreases");

  const int64_t texels = m * d.channels;
  const Eigen::Index shape_modes = d.shape.modes.cols();
  const Eigen::Index texture_modes = l.texture_modes.cols();
  v.Size(name + " texture_mean", static_cast<size_t>(l.texture_mean.size()), texels);
  v.Finite(name + " texture_mean", l.texture_mean);
  v.Dims(name + " texture_modes", l.texture_modes.rows(), texture_modes, texels, texture_modes);
  v.Finite(name + " texture_modes", l.texture_modes);
  v.AtMost(name + " texture mode count", texture_modes, "the texture length", texels);
  v.Size(name + " texture_eigenvalues", static_cast<size_t>(l.texture_eigenvalues.size()), texture_modes);
  v.Variances(name + " texture eigenvalue", l.texture_eigenvalues);
  v.NonNegative(name + " texture_total_variance", l.texture_total_variance);

  const Eigen::Index p = l.combined_modes.cols();
  v.Dims(name + " combined_modes", l.combined_modes.rows(), p, shape_modes + texture_modes, p);
  v.Finite(name + " combined_modes", l.combined_modes);
  v.AtMost(name + " combined mode count", p, "the shape and texture mode count", shape_modes + texture_modes);
  v.Size(name + " combined_eigenvalues", static_cast<size_t>(l.combined_eigenvalues.size()), p);
  v.Variances(name + " combined eigenvalue", l.combined_eigenvalues);
  v.NonNegative(name + " combined_total_variance", l.combined_total_variance);
  v.Dims(name + " shape_from_params", l.shape_from_params.rows(), l.shape_from_params.cols(), 2 * n, p);
  v.Finite(name + " shape_from_params", l.shape_from_params);
  v.Dims(name + " texture_from_params", l.texture_from_params.rows(), l.texture_from_params.cols(), texels, p);
  v.Finite(name + " texture_from_params", l.texture_from_params);
  v.Dims(name + " predictor", l.predictor.rows(), l.predictor.cols(), 4 + p, texels);
  v.Finite(name + " predictor", l.predictor);

  v.NonNegative(name + " error_threshold", l.error_threshold);
  // The initialiser spaces its search grid by these ranges (scale steps of
  // 1 + 1.5 x convergence_scale, counted by a logarithm that a range of
  // 1e300 overflows); the builder measures at most 0.8 radii, 30 % and 30
  // degrees, so the bounds leave room without reaching overflow.
  v.InRange(name + " convergence_translation", l.convergence_translation, 0, 10);
  v.InRange(name + " convergence_scale", l.convergence_scale, 0, 1);
  v.InRange(name + " convergence_rotation", l.convergence_rotation, 0, 3.14159265358979323846);
}

void Validate(const std::string& path, const ModelData& d) {
  const Validator v(path);
  const int n = d.num_points;
  if (n < kMinPoints || n > kMaxPoints)
    v.Fail("num_points " + std::to_string(n) + " is outside [" + std::to_string(kMinPoints) + ", " +
           std::to_string(kMaxPoints) + "]");
  if (d.channels != 1 && d.channels != 3) v.Fail("channels " + std::to_string(d.channels) + " is not 1 or 3");
  if (d.num_samples < 0) v.Fail("num_samples " + std::to_string(d.num_samples) + " is negative");
  if (const std::string problem = ModelNameProblem(d.name); !problem.empty())
    v.Fail("the class name " + problem);
  if (!d.topology.empty()) {
    v.Size("topology", d.topology.size(), n);
    for (size_t i = 0; i < d.topology.size(); ++i) {
      const LandmarkInfo& t = d.topology[i];
      if (t.path < 0 || t.flags < 0 || t.flags > 15 || t.connects_from < 0 || t.connects_from >= n ||
          t.connects_to < 0 || t.connects_to >= n)
        v.Fail("topology entry " + std::to_string(i) + " is invalid (path, flags or connectivity out of range)");
    }
  }
  if (d.triangles.empty()) v.Fail("the model has no triangles");
  for (size_t i = 0; i < d.triangles.size(); ++i) {
    const std::array<int, 3>& t = d.triangles[i];
    for (int k : t)
      if (k < 0 || k >= n)
        v.Fail("triangle " + std::to_string(i) + " has vertex " + std::to_string(k) + " outside [0, " +
               std::to_string(n - 1) + "]");
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2])
      v.Fail("triangle " + std::to_string(i) + " repeats a vertex");
  }
  v.Size("shape mean", static_cast<size_t>(d.shape.mean.size()), 2 * int64_t{n});
  v.Finite("shape mean", d.shape.mean);
  v.Dims("shape modes", d.shape.modes.rows(), d.shape.modes.cols(), 2 * int64_t{n}, d.shape.modes.cols());
  v.Finite("shape modes", d.shape.modes);
  v.AtMost("shape mode count", d.shape.modes.cols(), "2 x num_points", 2 * int64_t{n});
  v.Size("shape eigenvalues", static_cast<size_t>(d.shape.eigenvalues.size()), d.shape.modes.cols());
  v.Variances("shape eigenvalue", d.shape.eigenvalues);
  v.NonNegative("shape total_variance", d.shape.total_variance);
  {
    const Eigen::Map<const Eigen::Matrix2Xd> mean(d.shape.mean.data(), 2, n);
    const Eigen::Vector2d extent = mean.rowwise().maxCoeff() - mean.rowwise().minCoeff();
    if (!(extent.x() >= kMinMeanExtent && extent.y() >= kMinMeanExtent && extent.x() <= kMaxMeanExtent &&
          extent.y() <= kMaxMeanExtent))
      v.Fail("shape mean spans " + Validator::Text(extent.x()) + " x " + Validator::Text(extent.y()) +
              " model units, a degenerate shape (each side must be in [" + Validator::Text(kMinMeanExtent) + ", " +
             Validator::Text(kMaxMeanExtent) + "])");
  }
  v.Positive("ws", d.ws);
  if (!(std::isfinite(d.mean_size) && d.mean_size >= kMinMeanSize && d.mean_size <= kMaxMeanSize))
    v.Fail("mean_size = " + Validator::Text(d.mean_size) + " is not in [" + Validator::Text(kMinMeanSize) + ", " +
           Validator::Text(kMaxMeanSize) + "] pixels");
  if (d.levels.empty() || d.levels.size() > static_cast<size_t>(kMaxLevels))
    v.Fail("level count " + std::to_string(d.levels.size()) + " is outside [1, " + std::to_string(kMaxLevels) + "]");
  for (size_t i = 0; i < d.levels.size(); ++i)
    ValidateLevel(v, d, d.levels[i], "level " + std::to_string(i));
}

// ---- files ---------------------------------------------------------------

std::string ErrnoText() { return std::strerror(errno); }

// Writes to a unique temporary file beside `path`, then renames it over
// `path`, so that readers see the old model or the new one, never half.
void WriteAtomically(const std::string& path, const std::string& bytes) {
  std::string temp = path + ".tmp.XXXXXX";
  const int fd = ::mkstemp(temp.data());
  if (fd < 0) throw Error(path + ": cannot create a temporary file beside it: " + ErrnoText());
  auto fail = [&](const std::string& what) {
    const std::string reason = ErrnoText();
    ::close(fd);
    ::unlink(temp.c_str());
    throw Error(path + ": " + what + ": " + reason);
  };
  if (::fchmod(fd, 0644) != 0) fail("cannot set permissions");
  size_t done = 0;
  while (done < bytes.size()) {
    ssize_t k = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) fail("write failed");
    done += static_cast<size_t>(k);
  }
  if (::fsync(fd) != 0) fail("fsync failed");
  if (::close(fd) != 0) {
    const std::string reason = ErrnoText();
    ::unlink(temp.c_str());
    throw Error(path + ": close failed: " + reason);
  }
  if (::rename(temp.c_str(), path.c_str()) != 0) {
    const std::string reason = ErrnoText();
    ::unlink(temp.c_str());
    throw Error(path + ": cannot rename the temporary file into place: " + reason);
  }
}

// Closes a file descriptor on every path out of Load.
class FileDescriptor {
 public:
  explicit FileDescriptor(int fd) : fd_(fd) {}
  FileDescriptor(const FileDescriptor&) = delete;
  FileDescriptor& operator=(const FileDescriptor&) = delete;
  ~FileDescriptor() {
    if (fd_ >= 0) ::close(fd_);
  }
  int get() const { return fd_; }

 private:
  int fd_;
};

// Reads exactly `size` bytes at `offset`; false at end of file.
bool ReadAt(int fd, unsigned char* out, size_t size, off_t offset) {
  size_t done = 0;
  while (done < size) {
    const ssize_t k = ::pread(fd, out + done, size - done, offset + static_cast<off_t>(done));
    if (k < 0 && errno == EINTR) continue;
    if (k < 0) throw Error(ErrnoText());
    if (k == 0) return false;
    done += static_cast<size_t>(k);
  }
  return true;
}

// Opens `path` as a model file: a directory, FIFO, socket or device is
// refused by what it is (without opening it: opening a FIFO blocks until a
// writer appears), and the file descriptor is checked again after opening
// in case the path was replaced in between.
int OpenModelFile(const std::string& path, struct stat* st) {
  auto kind_error = [&](mode_t mode) -> std::string {
    if (S_ISDIR(mode)) return path + ": is a directory, not a model file";
    return path + ": is not a regular file (a FIFO, socket or device), not a model file";
  };
  if (::stat(path.c_str(), st) != 0) {
    if (errno == ENOENT || errno == ENOTDIR) throw Error(path + ": no such model file");
    throw Error(path + ": cannot open model file: " + ErrnoText());
  }
  if (!S_ISREG(st->st_mode)) throw Error(kind_error(st->st_mode));
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) throw Error(path + ": cannot open model file: " + ErrnoText());
  if (::fstat(fd, st) != 0 || !S_ISREG(st->st_mode)) {
    const std::string message = S_ISREG(st->st_mode) ? path + ": cannot stat: " + ErrnoText() : kind_error(st->st_mode);
    ::close(fd);
    throw Error(message);
  }
  return fd;
}

// The header is read and checked on its own, and the file's size against
// the payload length it declares, before the rest is read: a wrong file is
// refused after reading 20 bytes, whatever its size.
std::string ReadModelFile(const std::string& path) {
  struct stat st {};
  const FileDescriptor fd(OpenModelFile(path, &st));
  const uint64_t file_size = static_cast<uint64_t>(st.st_size);
  std::string bytes(kHeaderBytes, '\0');
  auto* data = reinterpret_cast<unsigned char*>(bytes.data());
  size_t have = 0;
  try {
    have = ReadAt(fd.get(), data, kHeaderBytes, 0) ? kHeaderBytes : static_cast<size_t>(std::min<uint64_t>(file_size, kHeaderBytes));
  } catch (const Error& e) {
    throw Error(path + ": cannot read model file: " + e.what());
  }
  if (have < sizeof(kMagic) || std::memcmp(data, kMagic, sizeof(kMagic)) != 0)
    throw Error(path + ": not an AAM model file (bad magic)");
  if (have >= sizeof(kMagic) + sizeof(uint32_t)) {
    Reader version(path, data + sizeof(kMagic), sizeof(uint32_t));
    const uint32_t v = version.Get<uint32_t>("version");
    if (v < kOldestReadableVersion || v > kFormatVersion)
      throw Error(path + ": unsupported model format version " + std::to_string(v) + " (this build reads versions " +
                  std::to_string(kOldestReadableVersion) + " to " + std::to_string(kFormatVersion) +
                  "; rebuild the model with aam-build)");
  }
  if (have < kHeaderBytes || file_size < kHeaderBytes + kChecksumBytes)
    throw Error(path + ": truncated: " + std::to_string(file_size) + " bytes is too short for a model");
  Reader header(path, data + sizeof(kMagic) + sizeof(uint32_t), sizeof(uint64_t));
  const uint64_t payload = header.Get<uint64_t>("payload length");
  if (payload > kMaxPayloadBytes)
    throw Error(path + ": the header declares a payload of " + std::to_string(payload) +
                " bytes, more than any model (limit " + kMaxPayloadText + ")");
  const uint64_t expected = kHeaderBytes + payload + kChecksumBytes;
  if (file_size != expected)
    throw Error(path + ": " + (file_size < expected ? "truncated" : "oversized") + ": the file is " +
                std::to_string(file_size) + " bytes, its header declares " + std::to_string(expected));
  bytes.resize(static_cast<size_t>(expected));
  data = reinterpret_cast<unsigned char*>(bytes.data());
  unsigned char extra = 0;
  bool complete = false;
  try {
    complete = ReadAt(fd.get(), data + kHeaderBytes, static_cast<size_t>(expected - kHeaderBytes), kHeaderBytes) &&
               !ReadAt(fd.get(), &extra, 1, static_cast<off_t>(expected));
  } catch (const Error& e) {
    throw Error(path + ": cannot read model file: " + e.what());
  }
  if (!complete) throw Error(path + ": cannot read model file (changed while reading?)");
  return bytes;
}

}  // namespace

Model Model::Load(const std::string& path) {
  const std::string bytes = ReadModelFile(path);
  const auto* data = reinterpret_cast<const unsigned char*>(bytes.data());
  const size_t body = bytes.size() - kChecksumBytes;
  Reader trailer(path, data + body, kChecksumBytes);
  if (trailer.Get<uint64_t>("checksum") != internal::ModelFileChecksum(data, body))
    throw Error(path + ": checksum mismatch: the file is truncated or corrupted");
  Reader version(path, data + sizeof(kMagic), sizeof(uint32_t));
  const uint32_t v = version.Get<uint32_t>("version");
  Reader payload(path, data + kHeaderBytes, body - kHeaderBytes);
  ModelData model = Parse(payload, v);
  Validate(path, model);
  return internal::Freeze(std::move(model));
}

namespace {

// A file's identity: device, inode, size, modification time (ns).
using FileKey = std::tuple<dev_t, ino_t, off_t, long long>;

bool KeyOf(const std::string& path, FileKey* key) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) return false;
  *key = {st.st_dev, st.st_ino, st.st_size,
          static_cast<long long>(st.st_mtim.tv_sec) * 1'000'000'000LL + st.st_mtim.tv_nsec};
  return true;
}

}  // namespace

Model Model::LoadShared(const std::string& path) {
  static std::mutex mu;
  static std::map<FileKey, std::weak_ptr<const internal::ModelData>> cache;
  FileKey before{};
  const bool known = KeyOf(path, &before);
  if (known) {
    std::lock_guard<std::mutex> lock(mu);
    if (auto it = cache.find(before); it != cache.end()) {
      if (std::shared_ptr<const internal::ModelData> live = it->second.lock()) return Model(std::move(live));
      cache.erase(it);
    }
  }
  Model model = Load(path);
  // Cached only when the file did not change while it was read.
  FileKey after;
  if (known && KeyOf(path, &after) && after == before) {
    std::lock_guard<std::mutex> lock(mu);
    for (auto it = cache.begin(); it != cache.end();) it = it->second.expired() ? cache.erase(it) : std::next(it);
    cache[after] = model.data_;
  }
  return model;
}

void Model::Save(const std::string& path) const {
  // A model that Load would refuse is not written in the first place.
  Validate(path + " (saving)", *data_);
  WriteAtomically(path, Serialize(*data_));
}

}  // namespace aam

namespace aam::internal {

uint64_t ModelFileChecksum(const unsigned char* data, size_t size) {
  uint64_t h = 14695981039346656037ull;  // FNV-1a, 64 bit
  for (size_t i = 0; i < size; ++i) {
    h ^= data[i];
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace aam::internal
