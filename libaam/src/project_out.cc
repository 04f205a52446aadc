#include "project_out.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "level_evaluator.h"
#include "model_data.h"

namespace aam::internal {

namespace {
constexpr double kMinStepReferencePx = 0.01;

// Separable Gaussian of standard deviation `sigma` (pixels), zero outside.
template <typename Plane>
Plane GaussianBlur(const Plane& in, double sigma) {
  const int r = std::max(1, static_cast<int>(std::ceil(3 * sigma)));
  std::vector<float> k(static_cast<size_t>(2 * r + 1));
  float sum = 0;
  for (int i = -r; i <= r; ++i) sum += k[static_cast<size_t>(i + r)] = static_cast<float>(std::exp(-0.5 * i * i / (sigma * sigma)));
  for (float& v : k) v /= sum;
  const Eigen::Index h = in.rows(), w = in.cols();
  Plane rows = Plane::Zero(h, w), out = Plane::Zero(h, w);
  for (Eigen::Index y = 0; y < h; ++y)
    for (Eigen::Index x = 0; x < w; ++x)
      for (int i = -r; i <= r; ++i)
        if (x + i >= 0 && x + i < w) rows(y, x) += k[static_cast<size_t>(i + r)] * in(y, x + i);
  for (Eigen::Index y = 0; y < h; ++y)
    for (Eigen::Index x = 0; x < w; ++x)
      for (int i = -r; i <= r; ++i)
        if (y + i >= 0 && y + i < h) out(y, x) += k[static_cast<size_t>(i + r)] * rows(y + i, x);
  return out;
}
// A step is tried whole, then halved up to this many times.
constexpr int kMaxHalvings = 3;
}  // namespace

namespace {

// dW/dp_j at a sample: its triangle's vertex directions (column j of the
// 2n x (4 + t_s) `directions`) blended by its barycentric weights.
Eigen::Vector2d BlendDirection(const Eigen::MatrixXd& directions, const std::array<int, 3>& tri, const float* wgt,
                               Eigen::Index j) {
  double jx = 0, jy = 0;
  for (int v = 0; v < 3; ++v) {
    jx += wgt[v] * directions(2 * tri[static_cast<size_t>(v)], j);
    jy += wgt[v] * directions(2 * tri[static_cast<size_t>(v)] + 1, j);
  }
  return {jx, jy};
}

}  // namespace

void ProjectOutRefiner::Reset(const ModelData& model, int level, double gradient_sigma) {
  model_ = &model;
  lm_ = &model.levels.at(static_cast<size_t>(level));
  level_ = level;
  ev_.Reset(model, level);
  const Eigen::Index n2 = 2 * model.num_points;
  const Eigen::Index ts = model.shape.modes.cols();
  const Eigen::Index m = lm_->texture_mean.size();
  const Eigen::Index np = 4 + ts;
  shape_model_.resize(n2);
  shape_level_.setZero(n2);
  b_trial_.resize(ts);
  x_.resize(np);
  grad_.resize(np);
  step_.resize(np);
  inv_lambda_.resize(ts);
  for (Eigen::Index i = 0; i < ts; ++i)
    inv_lambda_(i) = 1.0 / std::max(model.shape.eigenvalues(i), 1e-300);
  r_.resize(m);
  r_plus_.resize(m);
  r_minus_.resize(m);
  d_.resize(m);
  proj_.resize(lm_->texture_modes.cols());
  jacobian_.resize(m, np);
  hessian_.resize(np, np);
  outlier_rows_.setZero(m, np);
  outlier_outer_.setZero(np, np);
  const Eigen::Index qmax = 2 + lm_->texture_modes.cols();
  outlier_index_.assign(static_cast<size_t>(m), 0);
  basis_out_.setZero(m, qmax);
  gram_.setZero(qmax, qmax);
  gram_f_.setZero(qmax, qmax);
  theta_.setZero(qmax);
  theta_f_.setZero(qmax);
  coupling_.setZero(qmax, np);
  coupling_f_.setZero(qmax, np);
  coupling_solved_.setZero(qmax, np);
  // Sized by a first factorisation (not by assigning LDLT(np): that copies
  // its not-yet-computed status field, which UBSan rightly flags).
  ldlt_.compute(Eigen::MatrixXd::Identity(np, np));

  // Inverse compositional, part 1: what does not depend on the texture
  // modes projected out. The gradient of the mean texture on the reference
  // frame (central differences between samples of the frame, one-sided at
  // its edge), per sample and channel.
  const WarpTable& warp = lm_->warp;
  const int ch = model.channels;
  const int w = warp.width, h = warp.height, npix = warp.num_pixels();
  // The mean texture as an image of the frame, smoothed within its mask
  // (Gaussian, normalised by the blurred mask): the
  // gradient of a sharp texture between neighbouring pixels linearises it
  // over less than a pixel, which shrinks the basin; the image side is
  // sampled bilinearly, which blurs about as much.
  // (Plain arrays, not cv::Mat: Reset runs on the tracker's search thread,
  // and OpenCV's lazily made globals are not synchronised visibly to TSan.)
  using Plane = Eigen::Array<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Plane mask = Plane::Zero(h, w);
  std::vector<Plane> planes(static_cast<size_t>(ch), Plane::Zero(h, w));
  for (int i = 0; i < npix; ++i) {
    const int x = warp.pixel_x[static_cast<size_t>(i)], y = warp.pixel_y[static_cast<size_t>(i)];
    mask(y, x) = 1.f;
    for (int k = 0; k < ch; ++k) planes[static_cast<size_t>(k)](y, x) = lm_->texture_mean(i * ch + k);
  }
  if (gradient_sigma > 0) {
    const Plane blurred_mask = GaussianBlur(mask, gradient_sigma);
    for (Plane& p : planes) p = GaussianBlur(p, gradient_sigma) / blurred_mask.max(1e-6f);
  }
  // Per pixel, its neighbours along x and y within the mask for central
  // differences (one-sided at the mask's edge, none across it), used for
  // the mean texture's gradient here and for the sampled texture's in the
  // polish.
  auto inside = [&](int x, int y) { return x >= 0 && y >= 0 && x < w && y < h && mask(y, x) > 0; };
  neighbours_.assign(static_cast<size_t>(npix), {0, 0, 0, 0});
  neighbour_scale_.assign(static_cast<size_t>(npix), {0.f, 0.f});
  {
    Eigen::Array<int32_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> index =
        Eigen::Array<int32_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>::Constant(h, w, -1);
    for (int i = 0; i < npix; ++i) index(warp.pixel_y[static_cast<size_t>(i)], warp.pixel_x[static_cast<size_t>(i)]) = i;
    for (int i = 0; i < npix; ++i) {
      const int x = warp.pixel_x[static_cast<size_t>(i)], y = warp.pixel_y[static_cast<size_t>(i)];
      for (int axis = 0; axis < 2; ++axis) {
        const int dx = axis == 0 ? 1 : 0, dy = 1 - dx;
        const bool lo = inside(x - dx, y - dy), hi = inside(x + dx, y + dy);
        const int32_t l = lo ? index(y - dy, x - dx) : i, u = hi ? index(y + dy, x + dx) : i;
        neighbours_[static_cast<size_t>(i)][2 * axis] = l;
        neighbours_[static_cast<size_t>(i)][2 * axis + 1] = u;
        neighbour_scale_[static_cast<size_t>(i)][axis] = lo && hi ? 0.5f : (lo || hi ? 1.f : 0.f);
      }
    }
  }
  // The smoothed mean texture back on the samples, and its gradient.
  Eigen::VectorXf smoothed(m);
  for (int i = 0; i < npix; ++i)
    for (int k = 0; k < ch; ++k)
      smoothed(i * ch + k) =
          planes[static_cast<size_t>(k)](warp.pixel_y[static_cast<size_t>(i)], warp.pixel_x[static_cast<size_t>(i)]);
  texture_gx_.resize(m);
  texture_gy_.resize(m);
  TextureGradient(smoothed);
  gradient_.resize(2, m);
  gradient_.row(0) = texture_gx_.cast<double>().transpose();
  gradient_.row(1) = texture_gy_.cast<double>().transpose();
  // How each vertex moves per unit of each parameter at the identity warp:
  // the similarity about the reference centroid (a - 1, b, tx, ty), then
  // the shape modes in reference pixels.
  const Eigen::Index n = model.num_points;
  const Eigen::Vector2d centre = warp.vertices.rowwise().mean();
  directions_.resize(n2, np);
  for (Eigen::Index k = 0; k < n; ++k) {
    const double rx = warp.vertices(0, k) - centre.x(), ry = warp.vertices(1, k) - centre.y();
    const double cols[4][2] = {{rx, ry}, {-ry, rx}, {1, 0}, {0, 1}};
    for (int j = 0; j < 4; ++j) {
      directions_(2 * k, j) = cols[j][0];
      directions_(2 * k + 1, j) = cols[j][1];
    }
  }
  directions_.rightCols(ts) = lm_->ref_scale * model.shape.modes;
  // Per triangle, the inverse of its reference edge matrix; per vertex, the
  // triangles it belongs to (the composition averages over them).
  const size_t nt = model.triangles.size();
  ref_inverse_.assign(nt, {0, 0, 0, 0});
  std::vector<std::vector<int>> of_vertex(static_cast<size_t>(n));
  for (size_t t = 0; t < nt; ++t) {
    const std::array<int, 3>& tri = model.triangles[t];
    const Eigen::Vector2d r0 = warp.vertices.col(tri[0]);
    const Eigen::Vector2d e1 = warp.vertices.col(tri[1]) - r0, e2 = warp.vertices.col(tri[2]) - r0;
    const double det = e1.x() * e2.y() - e2.x() * e1.y();
    if (std::abs(det) > 1e-12) ref_inverse_[t] = {e2.y() / det, -e2.x() / det, -e1.y() / det, e1.x() / det};
    for (int v : tri) of_vertex[static_cast<size_t>(v)].push_back(static_cast<int>(t));
  }
  vertex_triangles_.clear();
  vertex_triangle_begin_.assign(1, 0);
  for (const std::vector<int>& list : of_vertex) {
    vertex_triangles_.insert(vertex_triangles_.end(), list.begin(), list.end());
    vertex_triangle_begin_.push_back(static_cast<int>(vertex_triangles_.size()));
  }
  // Per sample, dW/dp: the barycentric blend of its triangle's vertex
  // directions (the rows of sd_ before the gradient).
  sample_dx_.resize(m, np);
  sample_dy_.resize(m, np);
  for (size_t t = 0; t + 1 < warp.triangle_begin.size(); ++t) {
    const std::array<int, 3>& tri = model.triangles[t];
    for (int i = warp.triangle_begin[t]; i < warp.triangle_begin[t + 1]; ++i) {
      const float* wgt = &warp.barycentric[3 * static_cast<size_t>(i)];
      for (Eigen::Index j = 0; j < np; ++j) {
        const Eigen::Vector2d d = BlendDirection(directions_, tri, wgt, j);
        for (int k = 0; k < ch; ++k) {
          sample_dx_(i * ch + k, j) = static_cast<float>(d.x());
          sample_dy_(i * ch + k, j) = static_cast<float>(d.y());
        }
      }
    }
  }
  polish_grad_.setZero(np);
  motion_.resize(n2);
  composed_.resize(2, n);
  instance_.resize(2, n);
  sd_modes_ = -2;
  PrepareSteepestDescent(static_cast<int>(lm_->texture_modes.cols()));
}

void ProjectOutRefiner::PrepareSteepestDescent(int modes) {
  const WarpTable& warp = lm_->warp;
  const int ch = model_->channels;
  const Eigen::Index m = lm_->texture_mean.size();
  const Eigen::Index np = directions_.cols();
  // Steepest descent: grad A0 . dW/dp, with dW/dp at a sample the
  // barycentric blend of its triangle's vertex directions.
  sd_.resize(m, np);
  for (size_t t = 0; t + 1 < warp.triangle_begin.size(); ++t) {
    const std::array<int, 3>& tri = model_->triangles[t];
    for (int i = warp.triangle_begin[t]; i < warp.triangle_begin[t + 1]; ++i) {
      const float* wgt = &warp.barycentric[3 * static_cast<size_t>(i)];
      for (Eigen::Index j = 0; j < np; ++j) {
        const Eigen::Vector2d d = BlendDirection(directions_, tri, wgt, j);
        for (int k = 0; k < ch; ++k)
          sd_(i * ch + k, j) = static_cast<float>(gradient_(0, i * ch + k) * d.x() + gradient_(1, i * ch + k) * d.y());
      }
    }
  }
  // Project out what the residual cannot show or the texture model
  // explains: the constant and the mean texture (the normalisation removes
  // bias and gain) and the modes. Gram-Schmidt, twice for accuracy.
  const Eigen::Index q = 2 + modes;
  basis_.resize(m, q);
  basis_.col(0).setConstant(1.0f);
  basis_.col(1) = lm_->texture_mean;
  if (modes > 0) basis_.rightCols(modes) = lm_->texture_modes.leftCols(modes);
  Eigen::Index kept = 0;
  for (Eigen::Index c = 0; c < q; ++c) {
    Eigen::VectorXf v = basis_.col(c);
    for (int pass = 0; pass < 2; ++pass)
      for (Eigen::Index k = 0; k < kept; ++k) v -= basis_.col(k).dot(v) * basis_.col(k);
    const float norm = v.norm();
    if (!(norm > 1e-3f)) continue;  // dependent on the earlier columns
    basis_.col(kept++) = v / norm;
  }
  basis_kept_ = kept;
  gram_ldlt_.compute(Eigen::MatrixXd::Identity(kept, kept));  // sized for PrepareWeights (no allocation there)
  for (Eigen::Index j = 0; j < np; ++j)
    for (int pass = 0; pass < 2; ++pass)
      sd_.col(j) -= basis_.leftCols(kept) * (basis_.leftCols(kept).transpose() * sd_.col(j));
  hessian_sd_.resize(np, np);
  for (Eigen::Index i = 0; i < np; ++i)
    for (Eigen::Index k = i; k < np; ++k)
      hessian_sd_(i, k) = hessian_sd_(k, i) = static_cast<double>(sd_.col(i).dot(sd_.col(k)));
  sd_modes_ = modes;
}

void ProjectOutRefiner::Compose(double k, Similarity& pose, Eigen::VectorXd& b) {
  const WarpTable& warp = lm_->warp;
  const Eigen::Index n = model_->num_points;
  // The reference vertices moved by the inverse increment, W(x; -k delta)
  // (motion_ = the vertex motion of delta), carried through the current
  // warp: each vertex by the affine map of every triangle it belongs to,
  // averaged (Matthews & Baker, section 4.1).
  const Eigen::VectorXd& x = shape_level_;
  const double up = std::ldexp(1.0, level_);  // into level-0 pixels
  for (Eigen::Index v = 0; v < n; ++v) {
    const double yx = warp.vertices(0, v) - k * motion_(2 * v), yy = warp.vertices(1, v) - k * motion_(2 * v + 1);
    double sx = 0, sy = 0;
    int count = 0;
    for (int it = vertex_triangle_begin_[static_cast<size_t>(v)]; it < vertex_triangle_begin_[static_cast<size_t>(v) + 1];
         ++it) {
      const int t = vertex_triangles_[static_cast<size_t>(it)];
      const std::array<int, 3>& tri = model_->triangles[static_cast<size_t>(t)];
      const std::array<double, 4>& inv = ref_inverse_[static_cast<size_t>(t)];
      const double dx = yx - warp.vertices(0, tri[0]), dy = yy - warp.vertices(1, tri[0]);
      const double u = inv[0] * dx + inv[1] * dy, w = inv[2] * dx + inv[3] * dy;
      const double x0 = x(2 * tri[0]), y0 = x(2 * tri[0] + 1);
      sx += x0 + u * (x(2 * tri[1]) - x0) + w * (x(2 * tri[2]) - x0);
      sy += y0 + u * (x(2 * tri[1] + 1) - y0) + w * (x(2 * tri[2] + 1) - y0);
      ++count;
    }
    if (count == 0) {  // a vertex of no triangle: it moves with the pose alone
      sx = x(2 * v);
      sy = x(2 * v + 1);
      count = 1;
    }
    composed_(0, v) = up * sx / count;
    composed_(1, v) = up * sy / count;
  }
  // Back to (pose, b): the similarity from the model instance to the new
  // shape, then b from the shape in the model frame; twice, as the two
  // depend on each other. (Shape buffers: 2 x n with x, y interleaved in
  // memory, as the 2n vectors of the shape model.)
  Eigen::Map<Eigen::VectorXd> instance(instance_.data(), 2 * n);
  for (int pass = 0; pass < 2; ++pass) {
    instance = model_->shape.mean;
    if (b.size() > 0) instance.noalias() += model_->shape.modes * b;
    // AlignSimilarity throws for coincident points; leave the state then.
    if (!((instance_.colwise() - instance_.rowwise().mean()).squaredNorm() > 0)) return;
    pose = AlignSimilarity(instance_, composed_);
    if (b.size() == 0) break;
    // The new shape in the model frame, minus the mean, onto the modes.
    const Similarity inv = Inverse(pose);
    for (Eigen::Index v = 0; v < n; ++v) instance_.col(v) = inv * Eigen::Vector2d(composed_.col(v));
    instance -= model_->shape.mean;
    b.noalias() = model_->shape.modes.transpose() * instance;
  }
}

int ProjectOutRefiner::RefineInverseCompositional(const cv::Mat& img, const ProjectOutOptions& o, Similarity& pose,
                                                  Eigen::VectorXd& b, double* error) {
  const Eigen::Index ts = b.size();
  const Eigen::Index np = 4 + ts;
  if (!Start(img, o, pose, b, error)) return 0;
  if (modes_ != sd_modes_) PrepareSteepestDescent(modes_);
  // The Hessian is fixed: factorised once per call (the prior's weight
  // depends on the start's residual).
  hessian_ = hessian_sd_;
  if (outliers_ > 0) {
    // Without the outliers (PrepareWeights' list): sd_^T W sd_ = sd_^T sd_
    // minus their rows' outer products.
    const Eigen::Index q = basis_kept_, n = outliers_;
    for (Eigen::Index j = 0; j < n; ++j) outlier_rows_.row(j) = sd_.row(outlier_index_[static_cast<size_t>(j)]);
    outlier_outer_.noalias() = outlier_rows_.topRows(n).transpose() * outlier_rows_.topRows(n);
    hessian_ -= outlier_outer_.cast<double>();
    // And what the weighted projection (Residual) takes from the
    // steepest-descent images: S^T G^-1 S with S = B^T W sd = -B_out^T
    // sd_out (sd is orthogonal to B).
    coupling_f_.topRows(q).noalias() = basis_out_.topLeftCorner(n, q).transpose() * outlier_rows_.topRows(n);
    coupling_.topRows(q) = -coupling_f_.topRows(q).cast<double>();
    coupling_solved_.topRows(q) = gram_ldlt_.solve(coupling_.topRows(q));
    hessian_.noalias() -= coupling_.topRows(q).transpose() * coupling_solved_.topRows(q);
  }
  for (Eigen::Index i = 0; i < ts; ++i) hessian_(4 + i, 4 + i) += prior_ * inv_lambda_(i);
  hessian_.diagonal().array() += 1e-9 * hessian_.diagonal().maxCoeff() + 1e-300;
  ldlt_.compute(hessian_);
  int it = 0;
  for (; it < o.max_iterations; ++it) {
    // sd_ is orthogonal to the projected-out subspace, so sd_^T r_ sees
    // only the residual the texture model cannot explain.
    for (Eigen::Index j = 0; j < np; ++j) grad_(j) = static_cast<double>(sd_.col(j).dot(r_));
    // The prior pulls b - delta_b towards 0.
    for (Eigen::Index i = 0; i < ts; ++i) grad_(4 + i) += prior_ * inv_lambda_(i) * b(i);
    const double rel = ComposedStep(img, pose, b);
    if (rel < 0) break;
    if (rel < o.min_relative_decrease) { ++it; break; }
  }
  if (o.polish_iterations > 0) it += PolishForwardCompositional(img, o.polish_iterations, pose, b);
  if (error) *error = e_;
  return it;
}

int ProjectOutRefiner::PolishForwardCompositional(const cv::Mat& img, int iterations, Similarity& pose,
                                                  Eigen::VectorXd& b) {
  const Eigen::Index ts = b.size();
  // The evaluator's texture is the last one sampled, which may be a
  // rejected trial: sample the accepted state again.
  e_ = Residual(img, pose, b, r_);
  if (!std::isfinite(e_)) return 0;
  shape_level_ = ev_.shape_in_level();
  cost_ = Cost(e_, b);
  int it = 0;
  for (; it < iterations; ++it) {
    // The gradient of g, the normalised texture at the current state, on
    // the reference frame.
    const Eigen::VectorXf& g = ev_.image_texture();
    TextureGradient(g);
    // The gradient of E: J^T r with J the image's own Jacobian (forward
    // compositional): grad g . dW/dp through the normalisation, whose
    // derivative takes the constant and the g direction out of a change,
    // dg -> dg - mean(dg) - g (g . dg) / m; then projected off the basis as
    // r is. r is already projected (and weighted) and the constant is in
    // the basis, so J^T r = (grad g . dW/dp)^T s with s = r - g (g . r) / m:
    // Dx^T (gx .* s) + Dy^T (gy .* s), two m x (4 + t_s) products.
    const float along = static_cast<float>(g.dot(r_) / static_cast<double>(g.size()));
    r_minus_ = r_ - along * g;
    d_ = texture_gx_.cwiseProduct(r_minus_);
    r_minus_ = texture_gy_.cwiseProduct(r_minus_);
    polish_grad_.noalias() = sample_dx_.transpose() * d_;
    polish_grad_.noalias() += sample_dy_.transpose() * r_minus_;
    grad_ = polish_grad_.cast<double>();
    for (Eigen::Index i = 0; i < ts; ++i) grad_(4 + i) += prior_ * inv_lambda_(i) * b(i);
    // The Hessian stays the inverse-compositional one (ldlt_, with this
    // call's prior and outliers): positive definite, so the step descends
    // E, and a fixed point is where E's own gradient vanishes.
    if (ComposedStep(img, pose, b) < 0) break;
  }
  return it;
}

void ProjectOutRefiner::TextureGradient(const Eigen::VectorXf& g) {
  const int ch = model_->channels;
  for (size_t i = 0; i < neighbours_.size(); ++i) {
    const std::array<int32_t, 4>& nb = neighbours_[i];
    const std::array<float, 2>& sc = neighbour_scale_[i];
    const Eigen::Index s = static_cast<Eigen::Index>(i) * ch;
    for (int k = 0; k < ch; ++k) {
      texture_gx_(s + k) = sc[0] * (g(nb[1] * ch + k) - g(nb[0] * ch + k));
      texture_gy_(s + k) = sc[1] * (g(nb[3] * ch + k) - g(nb[2] * ch + k));
    }
  }
}

double ProjectOutRefiner::ComposedStep(const cv::Mat& img, Similarity& pose, Eigen::VectorXd& b) {
  step_ = ldlt_.solve(grad_);
  if (!step_.allFinite()) return -1;
  // Converged when no vertex would move by a hundredth of a reference
  // pixel: the trial sampling would be wasted (and on a steady track it is
  // most of the stage's cost).
  motion_.noalias() = directions_ * step_;
  if (motion_.cwiseAbs().maxCoeff() < kMinStepReferencePx) return -1;
  return LineSearch(img, pose, b, [&](double k, Similarity& trial_pose, Eigen::VectorXd& trial_b) {
    Compose(k, trial_pose, trial_b);
  });
}

void ProjectOutRefiner::PrepareWeights() {
  outliers_ = 0;
  if (!weights_) return;
  if (modes_ != sd_modes_) PrepareSteepestDescent(modes_);  // basis_ for this call's modes
  const Eigen::Index q = basis_kept_;
  for (Eigen::Index i = 0; i < weights_->size(); ++i)
    if ((*weights_)(i) == 0.f) {
      basis_out_.row(outliers_).head(q) = basis_.row(i).head(q);
      outlier_index_[static_cast<size_t>(outliers_++)] = static_cast<int32_t>(i);
    }
  if (outliers_ == 0) return;
  // G = B^T W B = I - B_out^T B_out (B orthonormal), factorised once per call.
  gram_f_.topLeftCorner(q, q).noalias() =
      basis_out_.topLeftCorner(outliers_, q).transpose() * basis_out_.topLeftCorner(outliers_, q);
  gram_.topLeftCorner(q, q) = -gram_f_.topLeftCorner(q, q).cast<double>();
  gram_.topLeftCorner(q, q).diagonal().array() += 1.0 + 1e-5;  // a ridge above G's float rounding
  gram_ldlt_.compute(gram_.topLeftCorner(q, q));
}

bool ProjectOutRefiner::Start(const cv::Mat& img, const ProjectOutOptions& o, Similarity& pose, Eigen::VectorXd& b,
                              double* error) {
  weights_ = o.weights && o.weights->size() == r_.size() ? o.weights : nullptr;
  const int tg = static_cast<int>(lm_->texture_modes.cols());
  modes_ = o.texture_modes < 0 ? tg : std::min(o.texture_modes, tg);
  PrepareWeights();
  limit_sigma_ = o.shape_limit_sigma;
  b_trial_ = b;
  ClampShape(b);
  if (o.start_sampled && b == b_trial_) e_ = ProjectResidual(ev_.AdoptSample(*o.start_sampled), r_);
  else e_ = Residual(img, pose, b, r_);
  if (!std::isfinite(e_)) {
    if (error) *error = e_;
    return false;
  }
  shape_level_ = ev_.shape_in_level();
  // The prior's weight in units of the residual: k s^2 with s^2 = E / m at
  // the start (what the texture model leaves unexplained per sample).
  prior_ = o.shape_prior * e_;
  cost_ = Cost(e_, b);
  return true;
}

void ProjectOutRefiner::ClampShape(Eigen::VectorXd& v) const {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    const double lim = limit_sigma_ * std::sqrt(std::max(0.0, model_->shape.eigenvalues(i)));
    v(i) = std::isfinite(v(i)) ? std::clamp(v(i), -lim, lim) : 0.0;
  }
}

double ProjectOutRefiner::Cost(double e_per_sample, const Eigen::VectorXd& b) const {
  double p = 0;
  for (Eigen::Index i = 0; i < b.size(); ++i) p += b(i) * b(i) * inv_lambda_(i);
  return e_per_sample * static_cast<double>(r_.size()) + prior_ * p;
}

template <typename MakeTrial>
double ProjectOutRefiner::LineSearch(const cv::Mat& img, Similarity& pose, Eigen::VectorXd& b, MakeTrial make_trial) {
  double k = 1.0;
  for (int s = 0; s < kMaxHalvings + 1; ++s, k *= 0.5) {
    Similarity trial_pose = pose;
    b_trial_ = b;
    make_trial(k, trial_pose, b_trial_);
    ClampShape(b_trial_);
    const double et = Residual(img, trial_pose, b_trial_, r_plus_);
    const double ct = Cost(et, b_trial_);
    if (std::isfinite(ct) && ct < cost_) {
      const double rel = (cost_ - ct) / std::max(cost_, 1e-300);
      pose = trial_pose;
      b.swap(b_trial_);
      r_.swap(r_plus_);
      cost_ = ct;
      e_ = et;
      shape_level_ = ev_.shape_in_level();
      return rel;
    }
  }
  return -1;
}

double ProjectOutRefiner::Residual(const cv::Mat& img, const Similarity& pose, const Eigen::VectorXd& b,
                                   Eigen::VectorXf& out) {
  shape_model_ = model_->shape.mean;
  if (b.size() > 0) shape_model_.noalias() += model_->shape.modes * b;
  return ProjectResidual(ev_.SampleShape(img, pose, shape_model_), out);
}

double ProjectOutRefiner::ProjectResidual(double inside, Eigen::VectorXf& out) {
  if (inside < 0.5) return std::numeric_limits<double>::infinity();
  // (I - Pg Pg^T)(g - gbar): the modes are orthonormal, so this is the part
  // of the texture the model cannot explain.
  out = ev_.image_texture() - lm_->texture_mean;
  if (outliers_ > 0) {
    // The weighted projection: the basis's coefficients fitted on the
    // inliers alone, theta = G^-1 B^T W (g - gbar) with G = B^T W B, so
    // that an occluder's residual does not leak into the inliers through
    // them (nor skew their gain and bias: B holds the constant and the mean
    // texture). B^T W v = B^T v - B_out^T v_out.
    const Eigen::Index q = basis_kept_;
    auto basis = basis_.leftCols(q);
    theta_f_.head(q).noalias() = basis.transpose() * out;
    for (Eigen::Index j = 0; j < outliers_; ++j)
      theta_f_.head(q) -= basis_out_.row(j).head(q).transpose() * out(outlier_index_[static_cast<size_t>(j)]);
    theta_.head(q) = gram_ldlt_.solve(theta_f_.head(q).cast<double>());
    theta_f_.head(q) = theta_.head(q).cast<float>();
    out.noalias() -= basis * theta_f_.head(q);
    out.array() *= weights_->array();
    const double n = weights_->sum();
    return n > 0 ? static_cast<double>(out.squaredNorm()) / n : std::numeric_limits<double>::infinity();
  }
  if (modes_ > 0) {
    proj_.head(modes_).noalias() = lm_->texture_modes.leftCols(modes_).transpose() * out;
    out.noalias() -= lm_->texture_modes.leftCols(modes_) * proj_.head(modes_);
  }
  if (weights_) {
    out.array() *= weights_->array();
    const double n = weights_->sum();
    return n > 0 ? static_cast<double>(out.squaredNorm()) / n : std::numeric_limits<double>::infinity();
  }
  return static_cast<double>(out.squaredNorm()) / static_cast<double>(out.size());
}

int ProjectOutRefiner::Refine(const cv::Mat& img, const ProjectOutOptions& o, Similarity& pose,
                              Eigen::VectorXd& b, double* error) {
  return o.method == ProjectOutOptions::Method::kFiniteDifference ? RefineFiniteDifference(img, o, pose, b, error)
                                                                  : RefineInverseCompositional(img, o, pose, b, error);
}

int ProjectOutRefiner::RefineFiniteDifference(const cv::Mat& img, const ProjectOutOptions& o, Similarity& pose,
                                              Eigen::VectorXd& b, double* error) {
  const Eigen::Index ts = b.size();
  const Eigen::Index np = 4 + ts;
  if (!Start(img, o, pose, b, error)) return 0;
  // Differences of about one pixel of this level per parameter: small enough
  // for the linearisation, large enough to average over the image's noise.
  int it = 0;
  bool jacobian_ok = true;
  for (; it < o.max_iterations; ++it) {
    const double h_pixel = std::ldexp(1.0, level_) / std::max(pose.scale(), 1e-12);
    for (Eigen::Index j = 0; j < np; ++j) {
      double h;
      Similarity plus = pose, minus = pose;
      if (j < 4) {
        h = h_pixel;
        double inc[4] = {0, 0, 0, 0};
        inc[j] = h;
        plus = pose * PoseIncrement(inc, 1.0);
        minus = pose * PoseIncrement(inc, -1.0);
        jacobian_ok = std::isfinite(Residual(img, plus, b, r_plus_)) &&
                      std::isfinite(Residual(img, minus, b, r_minus_));
      } else {
        h = h_pixel * std::sqrt(static_cast<double>(model_->num_points));
        b_trial_ = b;
        b_trial_(j - 4) += h;
        jacobian_ok = std::isfinite(Residual(img, pose, b_trial_, r_plus_));
        b_trial_(j - 4) -= 2 * h;
        jacobian_ok = jacobian_ok && std::isfinite(Residual(img, pose, b_trial_, r_minus_));
      }
      // A difference that left the image has no residual to difference:
      // stop at the last accepted state rather than step on a stale column.
      if (!jacobian_ok) break;
      jacobian_.col(j) = (r_plus_ - r_minus_) / static_cast<float>(2 * h);
    }
    if (!jacobian_ok) break;
    // Normal equations column by column (no GEMM, so no blocking buffers).
    for (Eigen::Index i = 0; i < np; ++i) {
      grad_(i) = static_cast<double>(jacobian_.col(i).dot(r_));
      for (Eigen::Index k = i; k < np; ++k)
        hessian_(i, k) = hessian_(k, i) = static_cast<double>(jacobian_.col(i).dot(jacobian_.col(k)));
    }
    for (Eigen::Index i = 0; i < ts; ++i) {
      hessian_(4 + i, 4 + i) += prior_ * inv_lambda_(i);
      grad_(4 + i) += prior_ * inv_lambda_(i) * b(i);
    }
    hessian_.diagonal().array() += 1e-9 * hessian_.diagonal().maxCoeff() + 1e-300;
    ldlt_.compute(hessian_);
    step_ = ldlt_.solve(grad_);
    if (!step_.allFinite()) break;
    const double rel = LineSearch(img, pose, b, [&](double k, Similarity& trial_pose, Eigen::VectorXd& trial_b) {
      double inc[4] = {-step_(0), -step_(1), -step_(2), -step_(3)};
      trial_pose = pose * PoseIncrement(inc, k);
      trial_b -= k * step_.tail(ts);
    });
    if (rel < 0) break;
    if (rel < o.min_relative_decrease) { ++it; break; }
  }
  if (error) *error = e_;
  return it;
}

}  // namespace aam::internal
