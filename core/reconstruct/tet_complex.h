#pragma once
// The tetrahedral domain the implicit function lives on: flat arrays, no CGAL.
#include <array>
#include <vector>

#include "mesh/types.h"

namespace varimesh::reconstruct {

struct TetComplex {
  std::vector<Point3> positions;         // the points, then the bounding-sphere points, then Steiner points
  std::vector<std::array<Index, 4>> tets;  // positively oriented
  std::size_t point_count = 0;           // vertices [0, point_count) are input points
  std::size_t sphere_count = 0;          // then the bounding-sphere points

  std::size_t vertex_count() const { return positions.size(); }
  std::size_t steiner_count() const { return positions.size() - point_count - sphere_count; }
};

// Second-order moments of a (union of) Voronoi cell(s), about the origin.
struct CellMoments {
  double volume = 0;
  Vector3 first{0, 0, 0};                 // ∫ x
  std::array<double, 6> second{};         // ∫ x xᵀ: xx, xy, xz, yy, yz, zz

  void add(const CellMoments& o) {
    volume += o.volume;
    for (int i = 0; i < 3; ++i) first[i] += o.first[i];
    for (int i = 0; i < 6; ++i) second[i] += o.second[i];
  }
};

using Tensor = std::array<double, 6>;

// A point inside the complex as a combination of its tetrahedron's corners
// (weights sum to 1). A point outside the complex gets its nearest vertex.
struct Barycentric {
  std::array<Index, 4> vertices{};
  std::array<double, 4> weights{};

  template <class Values>
  double of(const Values& values) const {
    double sum = 0;
    for (int k = 0; k < 4; ++k) sum += weights[k] * values[vertices[k]];
    return sum;
  }
};  // symmetric 3x3: xx, xy, xz, yy, yz, zz

}  // namespace varimesh::reconstruct
