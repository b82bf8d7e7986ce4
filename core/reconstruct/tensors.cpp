#include "reconstruct/tensors.h"

#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Search_traits_adapter.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/property_map.h>
#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>

namespace varimesh::reconstruct {
namespace {

using Kernel = CGAL::Simple_cartesian<double>;
using CgalPoint = Kernel::Point_3;
using PointMap = CGAL::Pointer_property_map<CgalPoint>::type;
using Traits = CGAL::Search_traits_adapter<std::size_t, PointMap, CGAL::Search_traits_3<Kernel>>;
using Search = CGAL::Orthogonal_k_neighbor_search<Traits>;
using Tree = Search::Tree;

// Measured on sampled spheres and tori: above about 100 the eigenfunction
// starts to follow the sampling's layers instead of the surface.
constexpr double kMaxElongation = 10;

struct Covariance {
  Tensor tensor;
  Vector3 direction;
  double anisotropy = 0;
};

Covariance covariance_of(const CellMoments& m) {
  Covariance c{{1, 0, 0, 1, 0, 1}, {0, 0, 1}, 0};
  if (!(m.volume > 0)) return c;
  Eigen::Matrix3d cov;
  const int row[6] = {0, 0, 0, 1, 1, 2}, col[6] = {0, 1, 2, 1, 2, 2};
  for (int k = 0; k < 6; ++k) {
    double v = m.second[k] - m.first[row[k]] * m.first[col[k]] / m.volume;
    cov(row[k], col[k]) = cov(col[k], row[k]) = v;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(cov);
  const Eigen::Vector3d values = eigen.eigenvalues();  // ascending
  if (!(values[2] > 0)) return c;
  // Scaled so its smallest eigenvalue is 1 (capped at kMaxElongation below the
  // largest): an isotropic cell gives the identity, the tensor of Steiner
  // points, and a reliable, elongated cell outweighs it along its axis.
  const double unit = std::max(values[0], values[2] / kMaxElongation);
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
  std::vector<CgalPoint> cgal_points;
  cgal_points.reserve(n);
  for (const auto& p : points) cgal_points.emplace_back(p[0], p[1], p[2]);
  std::vector<std::size_t> ids(n);
  for (std::size_t i = 0; i < n; ++i) ids[i] = i;
  PointMap point_map(cgal_points.data());
  Tree tree(ids.begin(), ids.end(), Tree::Splitter(), Traits(point_map));
  tree.build();

  const int k_max = std::max(1, std::min<int>(options.k_max, int(n) - 1));
  const int k_min = std::clamp(options.k_min, 1, k_max);
  PointTensors out;
  out.tensor.resize(n);
  out.direction.resize(n);
  out.anisotropy.resize(n);
  out.neighbours.resize(n);
  progress.report("covariances", 0.0, {{"points", double(n)}});
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 256), [&](const tbb::blocked_range<std::size_t>& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      // k_max + 1: the point itself comes first.
      Search search(tree, cgal_points[i], unsigned(k_max + 1), 0, true, Search::Distance(point_map));
      CellMoments unioned = cells[i];
      Covariance best;
      best.anisotropy = -1;
      int k = 0;
      for (auto it = search.begin(); it != search.end(); ++it) {
        if (it->first == i) continue;
        unioned.add(cells[it->first]);
        if (++k < k_min) continue;
        Covariance c = covariance_of(unioned);
        if (c.anisotropy > best.anisotropy) {
          best = c;
          out.neighbours[i] = k;
        }
        if (best.anisotropy >= options.anisotropy_stop || k >= k_max) break;
      }
      if (best.anisotropy < 0) {  // fewer neighbours than k_min
        best = covariance_of(unioned);
        out.neighbours[i] = k;
      }
      out.tensor[i] = best.tensor;
      out.direction[i] = best.direction;
      out.anisotropy[i] = best.anisotropy;
    }
  });
  progress.check_cancelled();
  return out;
}

}  // namespace varimesh::reconstruct
