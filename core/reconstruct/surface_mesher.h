#pragma once
// Stage 6 of reconstruction, default method: the iso-surface of f meshed by
// Delaunay refinement and filtering (Boissonnat–Oudot, CGAL's surface mesher),
// which the reference prefers to marching methods. Its own sampling, coarser
// than the input points, does not follow the sampling-scale wiggles of the
// level set that marching tetrahedra reproduces as tiny handles. Its output can
// differ slightly between runs: CGAL's refinement queue breaks ties by address.
#include <Eigen/Core>
#include <cstdint>
#include <optional>

#include "common/progress.h"
#include "reconstruct/tet_complex.h"

namespace varimesh::reconstruct {

struct SurfaceMesherCriteria {
  double angle_degrees = 25;  // lower bound on triangle angles (at most 30 for termination)
  double radius = 0;          // upper bound on surface Delaunay ball radii, in the complex's units
  double distance = 0;        // upper bound on centre-to-surface distance of those balls
  std::uint64_t max_evaluations = 100'000'000;  // of f: a level set the criteria cannot resolve stops here
  // Rounds of least-squares vertex placement after meshing (0: the vertices
  // stay on the level set and the facets cut chords below it).
  int fitting_iterations = 2;
};

// Why delaunay_surface_mesh gave no mesh.
enum class MesherFailure {
  none,
  budget_exceeded,  // the level set is far more complex than the criteria
  no_facets,        // the seeds' Delaunay triangulation had no facet on the level set
  cgal_failure,     // a precondition failure inside CGAL's refinement
};

struct SurfaceMesh {
  std::optional<TriangleMesh> mesh;  // empty on failure
  MesherFailure failure = MesherFailure::none;
};

// The level set f = iso, closed and manifold, each component facing towards
// increasing f. With `fitting_iterations` > 0 the vertices then move off the
// level set, along their normals, so that the facets fit it in least squares
// (the mesher's facets are chords below its curved parts). `inside` is a point where f < iso; the level set must lie
// within `bounding_radius` of it. `seeds` are points on or near the level set,
// a few on each component: the mesher's own initial points come from rays
// shot from `inside` and can miss a component. No mesh when the mesher spent
// its budget of evaluations (a level set far more complex than the criteria),
// when the seeds span no facet of the level set (too few of them on a
// convoluted component: the caller can retry with more), or when CGAL's
// refinement failed a precondition.
SurfaceMesh delaunay_surface_mesh(const TetComplex& complex, const Eigen::VectorXd& f, double iso, const Point3& inside,
                                  double bounding_radius, const std::vector<Point3>& seeds,
                                  const SurfaceMesherCriteria& criteria, Progress& progress);

}  // namespace varimesh::reconstruct
