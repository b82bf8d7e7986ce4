#include "reconstruct/tensors.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <optional>

#include "reconstruct/neighbours.h"

namespace varimesh::reconstruct {
namespace {

// Measured on sampled spheres and tori: above about 100 the eigenfunction
// starts to follow the sampling's layers instead of the surface.
constexpr double kMaxElongation = 10;

struct Covariance {
  Tensor tensor;
  Vector3 direction;
  double anisotropy = 0;
};

// Voronoi cell moments are sums over sub-tetrahedra through the Delaunay
// tetrahedra's circumcentres. Where four points lie nearly on a circle (a
// symmetric sampling: a torus's rings), a circumcentre is ill-conditioned,
// the signed pieces no longer cancel, and the sum is noise: a covariance
// far from positive semi-definite (a smallest eigenvalue of -1e16 against a
// largest of 1 was seen), which the most-anisotropic choice below would
// prefer. Such a covariance is no cell's: nullopt.
constexpr double kIndefinite = 1e-9;

std::optional<Covariance> covariance_of(const CellMoments& m) {
  Covariance c{{1, 0, 0, 1, 0, 1}, {0, 0, 1}, 0};
  if (!(m.volume > 0)) return std::nullopt;  // no cell has that: noise too
  Eigen::Matrix3d cov;
  const int row[6] = {0, 0, 0, 1, 1, 2}, col[6] = {0, 1, 2, 1, 2, 2};
  for (int k = 0; k < 6; ++k) {
    double v = m.second[k] - m.first[row[k]] * m.first[col[k]] / m.volume;
    cov(row[k], col[k]) = cov(col[k], row[k]) = v;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(cov);
  const Eigen::Vector3d values = eigen.eigenvalues();  // ascending
  if (!(values[2] > 0)) return std::nullopt;
  // Rounding alone leaves the smallest eigenvalue within about 1e-16 of the
  // uncentred second moment's trace of zero.
  const double rounding = 1e-12 * std::abs(m.second[0] + m.second[3] + m.second[5]);
  if (values[0] < -(kIndefinite * values[2] + rounding)) return std::nullopt;
  // Scaled so its smallest eigenvalue is 1 (capped at kMaxElongation below the
  // largest): an isotropic cell gives the identity, the tensor of Steiner
  // points, and a reliable, elongated cell outweighs it along its axis.
  const double unit = std::max(values[0], values[2] / kMaxElongation);
  if (values[0] < 0) {  // rounding: rebuilt without the negative part, so the tensor stays semi-definite
    const Eigen::Vector3d clamped = values.cwiseMax(0.0);
    cov = eigen.eigenvectors() * clamped.asDiagonal() * eigen.eigenvectors().transpose();
  }
  for (int k = 0; k < 6; ++k) c.tensor[k] = cov(row[k], col[k]) / unit;
  Eigen::Vector3d axis = eigen.eigenvectors().col(2);
  c.direction = {axis[0], axis[1], axis[2]};
  c.anisotropy = 1 - std::max(0.0, values[0]) / values[2];
  return c;
}

}  // namespace

PointTensors voronoi_pca_tensors(const std::vector<Point3>& points, const std::vector<CellMoments>& cells,
                                 const TensorOptions& options, Progress& progress) {
  const std::size_t n = points.size();
  const int k_max = std::max(1, std::min<int>(options.k_max, int(n) - 1));
  const int k_min = std::clamp(options.k_min, 1, k_max);
  PointTensors out;
  out.tensor.resize(n);
  out.direction.resize(n);
  out.anisotropy.resize(n);
  out.neighbours.resize(n);
  progress.report("covariances", 0.0, {{"points", double(n)}});
  for_each_nearest(points, k_max, [&](std::size_t i, const std::vector<std::size_t>& nearest) {
    CellMoments unioned = cells[i];
    Covariance best;
    best.anisotropy = -1;
    int k = 0;
    for (std::size_t j : nearest) {
      unioned.add(cells[j]);
      if (++k < k_min) continue;
      const std::optional<Covariance> c = covariance_of(unioned);
      if (!c) break;  // unions with this cell are noise too
      if (c->anisotropy > best.anisotropy) {
        best = *c;
        out.neighbours[i] = k;
      }
      if (best.anisotropy >= options.anisotropy_stop) break;
    }
    if (best.anisotropy < 0) {  // fewer neighbours than k_min, or only noise: isotropic
      best = covariance_of(unioned).value_or(Covariance{{1, 0, 0, 1, 0, 1}, {0, 0, 1}, 0});
      out.neighbours[i] = k;
    }
    out.tensor[i] = best.tensor;
    out.direction[i] = best.direction;
    out.anisotropy[i] = best.anisotropy;
  });
  progress.check_cancelled();
  return out;
}

}  // namespace varimesh::reconstruct
