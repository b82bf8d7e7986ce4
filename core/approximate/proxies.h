#pragma once
// Section 2.3.2.3-2.3.2.7: planar shape proxies, the L2 and L2,1 distortion of
// a triangle against a proxy in closed form, and best-fit proxies of regions.
#include <array>
#include <vector>

#include "mesh/types.h"

namespace varimesh::approximate {

enum class Metric { L2, L21 };

struct Proxy {
  Point3 point{0, 0, 0};    // X_i: the region's area-weighted barycentre
  Vector3 normal{0, 0, 1};  // N_i: unit normal
};

// Per-triangle quantities, computed once. Positions are taken relative to
// `origin` so second moments keep their precision far from the origin.
struct FaceGeometry {
  Point3 origin{0, 0, 0};
  std::vector<double> area;
  std::vector<Vector3> normal;    // unit
  std::vector<Point3> centroid;   // relative to origin
  std::vector<std::array<double, 6>> second_moment;  // ∫ x xᵀ dA (xx, xy, xz, yy, yz, zz), relative to origin
  std::vector<std::array<Point3, 3>> corners;         // relative to origin
};

FaceGeometry face_geometry(const TriangleMesh& mesh);

// Sufficient statistics to fit a proxy to any set of triangles; they add up,
// so a merge of two regions is fitted without visiting its faces.
struct ProxyMoments {
  double area = 0;
  Vector3 weighted_normal{0, 0, 0};
  Vector3 weighted_centroid{0, 0, 0};
  std::array<double, 6> second_moment{0, 0, 0, 0, 0, 0};

  void add(const FaceGeometry& faces, Index f);
  void add(const ProxyMoments& other);
};

// The proxy minimising the region's distortion. Positions are relative to the
// FaceGeometry origin. L2: barycentre and the smallest eigenvector of the
// covariance; L2,1: barycentre and the normalised area-weighted normal.
Proxy fit_proxy(const ProxyMoments& moments, Metric metric);

// E(T, P) in closed form: L2,1 = area |n - N|^2; L2 = ∫_T d(x, plane)^2 dA.
double face_error(const FaceGeometry& faces, Index f, const Proxy& proxy, Metric metric);

// Distortion of the region described by `moments` against its own best proxy,
// in closed form (no face visits): used to rank simulated merges.
double fitted_error(const ProxyMoments& moments, Metric metric);

}  // namespace varimesh::approximate
