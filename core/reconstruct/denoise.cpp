#include "reconstruct/denoise.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numbers>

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
  // The jet's surface normal above p (the PCA normal tilted by its slope).
  Eigen::Vector3d surface_normal(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d d = p - origin;
    const double x = d.dot(t1) * inverse_reach, y = d.dot(t2) * inverse_reach;
    const double dx = (c[1] + 2 * c[3] * x + c[4] * y) * inverse_reach;
    const double dy = (c[2] + c[4] * x + 2 * c[5] * y) * inverse_reach;
    return (normal - dx * t1 - dy * t2).normalized();
  }
  // p moved along the normal onto the jet.
  Eigen::Vector3d project(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d d = p - origin;
    return p + (height(d) - d.dot(normal)) * normal;
  }
};

// Per-neighbour weights in [0, 1], aligned with a `nearest` list (and so with
// any prefix of it); empty: every neighbour counts fully.
using Affinities = std::vector<double>;

// The jet of point i fitted to it and its nearest others by weighted least
// squares (Gaussian weights centred on i, scaled by the farthest neighbour,
// times the neighbours' affinities).
LocalJet fit_jet(const std::vector<Point3>& points, std::size_t i, const std::vector<std::size_t>& nearest,
                 const Affinities& affinity = {}) {
  LocalJet jet;
  if (nearest.size() < 6) return jet;
  auto affinity_of = [&](std::size_t n) { return affinity.empty() ? 1.0 : affinity[n]; };
  const Eigen::Vector3d p = to_eigen(points[i]);
  Eigen::Vector3d centroid = p;
  double mass = 1.0;
  for (std::size_t n = 0; n < nearest.size(); ++n) {
    centroid += affinity_of(n) * to_eigen(points[nearest[n]]);
    mass += affinity_of(n);
  }
  centroid /= mass;
  Eigen::Matrix3d covariance = (p - centroid) * (p - centroid).transpose();
  for (std::size_t n = 0; n < nearest.size(); ++n) {
    const Eigen::Vector3d d = to_eigen(points[nearest[n]]) - centroid;
    covariance += affinity_of(n) * d * d.transpose();
  }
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
  for (std::size_t n = 0; n < nearest.size(); ++n) {
    const Eigen::Vector3d q = to_eigen(points[nearest[n]]);
    accumulate(q, affinity_of(n) * std::exp(-(q - p).squaredNorm() * inverse_h2));
  }
  jet.c = normal_matrix.ldlt().solve(rhs);
  if (!jet.c.allFinite()) jet = LocalJet{};
  return jet;
}

// RMS height of the neighbours above the jet, with the fit's weights.
double fit_residual(const std::vector<Point3>& points, std::size_t i, const std::vector<std::size_t>& nearest,
                    const LocalJet& jet, const Affinities& affinity = {}) {
  const Eigen::Vector3d p = to_eigen(points[i]);
  const double inverse_h2 = 2.0 * jet.inverse_reach * jet.inverse_reach;
  double squares = 0, weights = 0;
  for (std::size_t n = 0; n < nearest.size(); ++n) {
    const Eigen::Vector3d q = to_eigen(points[nearest[n]]), d = q - jet.origin;
    const double weight = (affinity.empty() ? 1.0 : affinity[n]) * std::exp(-(q - p).squaredNorm() * inverse_h2);
    squares += weight * std::pow(d.dot(jet.normal) - jet.height(d), 2);
    weights += weight;
  }
  return weights > 0 ? std::sqrt(squares / weights) : 0.0;
}

// A point's jet and the neighbourhood it was fitted to.
struct ChosenJet {
  LocalJet jet;
  int neighbours = 0;   // 0: no jet
  double residual = 0;  // its fit residual
};

// The jet of the largest neighbourhood on the ladder whose fit residual stays
// within `residual_growth` times the smallest one's (see JetScales).
ChosenJet choose_jet(const std::vector<Point3>& points, std::size_t i, const std::vector<std::size_t>& nearest,
                     const std::vector<int>& ladder, double residual_growth, const Affinities& affinity = {}) {
  ChosenJet chosen;
  std::vector<std::size_t> subset;
  double smallest_residual = 0;
  for (std::size_t l = 0; l < ladder.size(); ++l) {
    const std::size_t size = std::min<std::size_t>(ladder[l], nearest.size());
    subset.assign(nearest.begin(), nearest.begin() + std::ptrdiff_t(size));
    const LocalJet jet = fit_jet(points, i, subset, affinity);
    if (jet.inverse_reach == 0) break;
    const double residual = fit_residual(points, i, subset, jet, affinity);
    if (l == 0) smallest_residual = residual;
    else if (residual > residual_growth * smallest_residual) break;  // curvature or another sheet: bias
    chosen = {jet, int(size), residual};
    if (size < std::size_t(ladder[l])) break;  // no more points
  }
  return chosen;
}

// A refit whose smallest neighbourhood weighs less than this many full
// neighbours (a quadratic has six coefficients) keeps the first fit.
constexpr double kMinimumJetMass = 12;

// How much neighbour j belongs to point i's side of a crease: 1 when j's
// guide normal is the one i's own jet expects there, falling off with the
// angle between them (scale: 1 / (1 - cos crease angle)). The expectation goes
// only half-way from i's normal to the normal its jet predicts at j: the full
// prediction follows a jet that rounds a crease across it (no separation; the
// noisy 20K rocker-arm's Chamfer 1.146e-3 against 1.095e-3, scratch), none
// trims curved tubes as if they were creases (the noisy knot, +4%, with 2 to 4
// spurious handles).
double side_affinity(const LocalJet& own_jet, const Eigen::Vector3d& own_guide, const Eigen::Vector3d& neighbour,
                     const Eigen::Vector3d& neighbour_guide, double angle_scale) {
  const Eigen::Vector3d expected = (own_guide + 0.5 * (own_jet.surface_normal(neighbour) - own_guide)).normalized();
  return std::exp(-(1.0 - std::abs(expected.dot(neighbour_guide))) * angle_scale);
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
  std::vector<ChosenJet> jets(points.size());
  for_each_nearest(points, ladder.back(), [&](std::size_t i, const std::vector<std::size_t>& nearest) {
    jets[i] = choose_jet(points, i, nearest, ladder, scales.residual_growth);
  });

  // Creases: the first jets round them off, and their normals (the guides)
  // turn across them. Refitted with the neighbours weighted by how well their
  // guides agree, each jet keeps mostly to its own side.
  std::vector<Eigen::Vector3d> guide;
  const bool crease_aware = scales.crease_degrees > 0;
  const double angle_scale = crease_aware ? 1.0 / (1.0 - std::cos(scales.crease_degrees * std::numbers::pi / 180)) : 0.0;
  if (crease_aware) {
    guide.assign(points.size(), Eigen::Vector3d::Zero());
    for (std::size_t i = 0; i < points.size(); ++i)
      if (jets[i].neighbours > 0) guide[i] = jets[i].jet.surface_normal(to_eigen(points[i]));
    std::vector<ChosenJet> refitted(points.size());
    for_each_nearest(points, ladder.back(), [&](std::size_t i, const std::vector<std::size_t>& nearest) {
      refitted[i] = jets[i];  // kept where the refit has too little to stand on
      if (jets[i].neighbours == 0) return;
      // A neighbour without a first jet has a zero guide: it counts for
      // almost nothing (exp(-angle_scale)).
      Affinities affinity(nearest.size());
      double smallest_mass = 0;  // of the smallest neighbourhood
      for (std::size_t n = 0; n < nearest.size(); ++n) {
        affinity[n] = side_affinity(jets[i].jet, guide[i], to_eigen(points[nearest[n]]), guide[nearest[n]], angle_scale);
        if (n < std::size_t(ladder.front())) smallest_mass += affinity[n];
      }
      if (smallest_mass < kMinimumJetMass) return;
      const ChosenJet refit = choose_jet(points, i, nearest, ladder, scales.residual_growth, affinity);
      if (refit.neighbours > 0) refitted[i] = refit;
    });
    jets = std::move(refitted);
  }

  // The projections onto the neighbours' jets have partly independent errors:
  // their mean has less noise than the point's own projection. Each counts by
  // its jet's precision (neighbours over squared residual, relative to the
  // point's own) and, near creases, by the agreement of the two points' guides
  // (not the half-way expectation of the refit).
  std::vector<Point3> smoothed = points;
  for_each_nearest(points, ladder.back(), [&](std::size_t i, const std::vector<std::size_t>& nearest) {
    const ChosenJet& own = jets[i];
    if (own.neighbours == 0) return;
    const Eigen::Vector3d p = to_eigen(points[i]);
    const double inverse_h2 = 2.0 * own.jet.inverse_reach * own.jet.inverse_reach;
    Eigen::Vector3d sum = own.jet.project(p);
    double total = 1.0;
    for (std::size_t n = 0; n < std::min<std::size_t>(nearest.size(), own.neighbours); ++n) {
      const std::size_t j = nearest[n];
      const ChosenJet& other = jets[j];
      // A neighbour across a thin part or a sharp edge has another normal.
      if (other.neighbours == 0 || std::abs(other.jet.normal.dot(own.jet.normal)) < 0.5) continue;
      double weight = std::exp(-(to_eigen(points[j]) - p).squaredNorm() * inverse_h2);
      if (own.residual > 0 && other.residual > 0)
        weight *= double(other.neighbours) / own.neighbours * std::pow(own.residual / other.residual, 2);
      if (crease_aware) weight *= std::exp(-(1.0 - std::abs(guide[i].dot(guide[j]))) * angle_scale);
      sum += weight * other.jet.project(p);
      total += weight;
    }
    const Eigen::Vector3d moved = sum / total;
    smoothed[i] = {moved[0], moved[1], moved[2]};
  });
  return smoothed;
}

}  // namespace varimesh::reconstruct
