#include "reconstruct/denoise.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "mesh/vector_math.h"
#include "reconstruct/neighbours.h"

namespace varimesh::reconstruct {
namespace {

Eigen::Vector3d to_eigen(const Point3& p) { return {p[0], p[1], p[2]}; }

// A height function z = c · (1, x, y, x², xy, y²) over a local frame, with
// (x, y) scaled by 1 / reach.
struct LocalJet {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero(), t1 = Eigen::Vector3d::UnitX(), t2 = Eigen::Vector3d::UnitY(),
                  normal = Eigen::Vector3d::UnitZ();
  Eigen::Matrix<double, 6, 1> c = Eigen::Matrix<double, 6, 1>::Zero();
  double inverse_reach = 0;  // 0: no jet (too few neighbours)

  static Eigen::Matrix<double, 6, 1> monomials(double x, double y) {
    Eigen::Matrix<double, 6, 1> m;
    m << 1, x, y, x * x, x * y, y * y;
    return m;
  }
  double height(const Eigen::Vector3d& d) const {
    return monomials(d.dot(t1) * inverse_reach, d.dot(t2) * inverse_reach).dot(c);
  }
  // p moved along the normal onto the jet.
  Eigen::Vector3d project(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d d = p - origin;
    return p + (height(d) - d.dot(normal)) * normal;
  }
};

// The jet of point i fitted to it and its nearest others by weighted least
// squares (Gaussian weights centred on i, scaled by the farthest neighbour).
LocalJet fit_jet(const std::vector<Point3>& points, std::size_t i, const std::vector<std::size_t>& nearest) {
  LocalJet jet;
  if (nearest.size() < 6) return jet;
  const Eigen::Vector3d p = to_eigen(points[i]);
  Eigen::Vector3d centroid = p;
  for (std::size_t j : nearest) centroid += to_eigen(points[j]);
  centroid /= double(nearest.size() + 1);
  Eigen::Matrix3d covariance = (p - centroid) * (p - centroid).transpose();
  for (std::size_t j : nearest) covariance += (to_eigen(points[j]) - centroid) * (to_eigen(points[j]) - centroid).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> pca(covariance);
  jet.origin = centroid;
  jet.t1 = pca.eigenvectors().col(2);
  jet.t2 = pca.eigenvectors().col(1);
  jet.normal = pca.eigenvectors().col(0);
  const double reach = (to_eigen(points[nearest.back()]) - p).norm();
  if (!(reach > 0)) return jet;
  jet.inverse_reach = 1.0 / reach;  // keeps the normal matrix well conditioned
  const double inverse_h2 = 2.0 / (reach * reach);
  Eigen::Matrix<double, 6, 6> normal_matrix = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> rhs = Eigen::Matrix<double, 6, 1>::Zero();
  auto accumulate = [&](const Eigen::Vector3d& q, double weight) {
    const Eigen::Vector3d d = q - centroid;
    const Eigen::Matrix<double, 6, 1> m = LocalJet::monomials(d.dot(jet.t1) * jet.inverse_reach, d.dot(jet.t2) * jet.inverse_reach);
    normal_matrix += weight * m * m.transpose();
    rhs += weight * m * d.dot(jet.normal);
  };
  accumulate(p, 1.0);
  for (std::size_t j : nearest) accumulate(to_eigen(points[j]), std::exp(-(to_eigen(points[j]) - p).squaredNorm() * inverse_h2));
  jet.c = normal_matrix.ldlt().solve(rhs);
  if (!jet.c.allFinite()) jet = LocalJet{};
  return jet;
}

// RMS height of the neighbours above the jet, with the fit's Gaussian weights.
double fit_residual(const std::vector<Point3>& points, std::size_t i, const std::vector<std::size_t>& nearest,
                    const LocalJet& jet) {
  const Eigen::Vector3d p = to_eigen(points[i]);
  const double inverse_h2 = 2.0 * jet.inverse_reach * jet.inverse_reach;
  double squares = 0, weights = 0;
  for (std::size_t j : nearest) {
    const Eigen::Vector3d q = to_eigen(points[j]), d = q - jet.origin;
    const double weight = std::exp(-(q - p).squaredNorm() * inverse_h2);
    squares += weight * std::pow(d.dot(jet.normal) - jet.height(d), 2);
    weights += weight;
  }
  return weights > 0 ? std::sqrt(squares / weights) : 0.0;
}

}  // namespace

double noise_level(const std::vector<Point3>& points, double spacing) {
  constexpr int kNeighbours = 16;
  if (points.size() <= std::size_t(kNeighbours) || !(spacing > 0)) return 0;
  std::vector<double> residual(points.size(), 0.0);
  for_each_nearest(points, kNeighbours, [&](std::size_t i, const std::vector<std::size_t>& nearest) {
    const LocalJet jet = fit_jet(points, i, nearest);
    if (jet.inverse_reach == 0) return;
    double squares = 0;
    for (std::size_t j : nearest) {
      const Eigen::Vector3d d = to_eigen(points[j]) - jet.origin;
      squares += std::pow(d.dot(jet.normal) - jet.height(d), 2);
    }
    residual[i] = std::sqrt(squares / double(nearest.size()));
  });
  auto mid = residual.begin() + std::ptrdiff_t(residual.size() / 2);
  std::nth_element(residual.begin(), mid, residual.end());
  return *mid / spacing;
}

std::vector<Point3> smooth_by_local_jets(const std::vector<Point3>& points, const JetScales& scales) {
  // The ladder of neighbourhood sizes, smallest first.
  std::vector<int> ladder{scales.neighbours};
  for (double factor : {1.5, 2.0, 3.0, 4.0, 6.0, 8.0})
    if (factor <= scales.max_scale) ladder.push_back(int(std::lround(factor * scales.neighbours)));
  std::vector<LocalJet> jets(points.size());
  std::vector<int> jet_neighbours(points.size(), 0);
  for_each_nearest(points, ladder.back(), [&](std::size_t i, const std::vector<std::size_t>& nearest) {
    std::vector<std::size_t> subset;
    double smallest_residual = 0;
    for (std::size_t l = 0; l < ladder.size(); ++l) {
      subset.assign(nearest.begin(), nearest.begin() + std::ptrdiff_t(std::min<std::size_t>(ladder[l], nearest.size())));
      const LocalJet jet = fit_jet(points, i, subset);
      if (jet.inverse_reach == 0) break;
      const double residual = fit_residual(points, i, subset, jet);
      if (l == 0) smallest_residual = residual;
      else if (residual > scales.residual_growth * smallest_residual) break;  // curvature or another sheet: bias
      jets[i] = jet;
      jet_neighbours[i] = int(subset.size());
      if (subset.size() < std::size_t(ladder[l])) break;  // no more points
    }
  });
  // The projections onto the neighbours' jets have partly independent errors:
  // their mean has less noise than the point's own projection.
  std::vector<Point3> smoothed = points;
  for_each_nearest(points, ladder.back(), [&](std::size_t i, const std::vector<std::size_t>& nearest) {
    if (jets[i].inverse_reach == 0) return;
    const Eigen::Vector3d p = to_eigen(points[i]);
    const double inverse_h2 = 2.0 * jets[i].inverse_reach * jets[i].inverse_reach;
    Eigen::Vector3d sum = jets[i].project(p);
    double total = 1.0;
    for (std::size_t n = 0; n < std::min<std::size_t>(nearest.size(), jet_neighbours[i]); ++n) {
      const std::size_t j = nearest[n];
      // A neighbour across a thin part or a sharp edge has another normal.
      if (jets[j].inverse_reach == 0 || std::abs(jets[j].normal.dot(jets[i].normal)) < 0.5) continue;
      const double weight = std::exp(-(to_eigen(points[j]) - p).squaredNorm() * inverse_h2);
      sum += weight * jets[j].project(p);
      total += weight;
    }
    const Eigen::Vector3d moved = sum / total;
    smoothed[i] = {moved[0], moved[1], moved[2]};
  });
  return smoothed;
}

}  // namespace varimesh::reconstruct
