#pragma once
// Stage 2 of reconstruction (2.2.2.1): Voronoi-PCA. Each point's tensor is the
// covariance of the union of its Voronoi cell with those of its k nearest
// neighbours, for the k in [k_min, k_max] that makes it most anisotropic.
#include <vector>

#include "common/progress.h"
#include "reconstruct/tet_complex.h"

namespace varimesh::reconstruct {

struct TensorOptions {
  int k_min = 5;                  // the search starts here: a lone cell can be thin inside the noise
  int k_max = 50;
  double anisotropy_stop = 0.99;  // stop growing the union once this anisotropic
};

struct PointTensors {
  std::vector<Tensor> tensor;       // covariance scaled so its smallest eigenvalue is 1 (identity when isotropic)
  std::vector<Vector3> direction;   // its principal axis: the unoriented normal estimate
  std::vector<double> anisotropy;   // 1 - smallest / largest eigenvalue
  std::vector<int> neighbours;      // the k that was kept
};

PointTensors voronoi_pca_tensors(const std::vector<Point3>& points, const std::vector<CellMoments>& cells,
                                 const TensorOptions& options, Progress& progress);

}  // namespace varimesh::reconstruct
