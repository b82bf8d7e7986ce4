#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "common/error.h"
#include "fixtures/shapes.h"
#include "mesh/convert.h"
#include "mesh/statistics.h"
#include "mesh/vector_math.h"
#include "reconstruct/delaunay.h"
#include "reconstruct/denoise.h"
#include "reconstruct/dual.h"
#include "reconstruct/eigen_solve.h"
#include "reconstruct/reconstruct.h"

using namespace varimesh;
namespace vr = varimesh::reconstruct;

namespace {

PointSet sphere_points(int count, double radius = 1.0, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0, 1);
  PointSet points;
  for (int i = 0; i < count; ++i) {
    double x = gauss(rng), y = gauss(rng), z = gauss(rng), r = std::sqrt(x * x + y * y + z * z);
    points.positions.push_back({radius * x / r, radius * y / r, radius * z / r});
  }
  return points;
}

// Area-uniform samples of the torus with radii R (tube centre) and r (tube).
PointSet torus_points(int count, double R, double r, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  PointSet points;
  while (int(points.size()) < count) {
    double a = 2 * M_PI * unit(rng), b = 2 * M_PI * unit(rng);
    if (unit(rng) > (R + r * std::cos(b)) / (R + r)) continue;  // rejection: the area element grows with the distance to the axis
    points.positions.push_back({(R + r * std::cos(b)) * std::cos(a), (R + r * std::cos(b)) * std::sin(a), r * std::sin(b)});
  }
  return points;
}

double radius_of(const Point3& p) { return std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]); }

// Mean |radius - 1| over the surface, not only its vertices (which the
// least-squares placement moves off the level set so that the facets fit
// it): area-weighted samples at the corners, edge midpoints and centroid of
// each triangle.
double mean_radius_error(const TriangleMesh& mesh) {
  static constexpr double kSamples[7][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0.5, 0.5, 0}, {0, 0.5, 0.5}, {0.5, 0, 0.5}, {1 / 3., 1 / 3., 1 / 3.}};
  double error = 0, total = 0;
  for (const auto& t : mesh.triangles) {
    const Point3 &a = mesh.positions[t[0]], &b = mesh.positions[t[1]], &c = mesh.positions[t[2]];
    const double area = norm(cross(sub(b, a), sub(c, a)));
    for (const auto& w : kSamples) {
      error += area * std::abs(radius_of(add(add(scale(a, w[0]), scale(b, w[1])), scale(c, w[2]))) - 1);
      total += area;
    }
  }
  return total > 0 ? error / total : INFINITY;
}

SurfaceStatistics statistics_of(const TriangleMesh& mesh) {
  NullProgress progress;
  return surface_statistics(to_polygon_mesh(mesh), {.self_intersections = false}, progress);
}

void expect_watertight(const SurfaceStatistics& s) {
  EXPECT_TRUE(s.closed);
  EXPECT_TRUE(s.manifold);
  EXPECT_TRUE(s.oriented);
}

// One closed, manifold, oriented piece of genus 0 facing outwards.
void expect_closed_sphere_topology(const TriangleMesh& surface) {
  SurfaceStatistics s = statistics_of(surface);
  expect_watertight(s);
  EXPECT_EQ(s.connected_components, 1u);
  ASSERT_TRUE(s.genus.has_value());
  EXPECT_EQ(*s.genus, 0);
  ASSERT_TRUE(s.volume.has_value());
  EXPECT_GT(*s.volume, 0);  // outward facing
}

}  // namespace

TEST(Reconstruct, VoronoiCellsOfTheDelaunayComplexTileItsHull) {
  PointSet points = sphere_points(500, 0.3);
  vr::TetComplex complex = vr::delaunay_with_bounding_sphere(points.positions, {0, 0, 0}, 1.0, 100);
  double hull = 0;
  for (const auto& t : complex.tets) {
    const auto &a = complex.positions[t[0]], &b = complex.positions[t[1]], &c = complex.positions[t[2]], &d = complex.positions[t[3]];
    Eigen::Matrix3d m;
    m << b[0] - a[0], c[0] - a[0], d[0] - a[0], b[1] - a[1], c[1] - a[1], d[1] - a[1], b[2] - a[2], c[2] - a[2], d[2] - a[2];
    EXPECT_GT(m.determinant(), 0);  // positively oriented
    hull += m.determinant() / 6;
  }
  std::vector<vr::CellMoments> cells = vr::voronoi_cell_moments(complex, complex.vertex_count());
  double total = 0;
  for (std::size_t i = 0; i < cells.size(); ++i) {
    total += cells[i].volume;
    if (i < points.size()) {
      EXPECT_GT(cells[i].volume, 0) << "point " << i;
    }
  }
  EXPECT_NEAR(total, hull, 1e-9 * hull);
  vr::EdgeGraph graph = vr::edge_graph(complex);
  for (double area : graph.dual_area) EXPECT_GT(area, -1e-12);  // Delaunay: non-negative dual faces
}

TEST(Reconstruct, GeneralizedEigenSolveMatchesADenseSolver) {
  const int n = 60;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> unit(-1, 1);
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n, n), b = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i) {  // banded symmetric A, diagonally dominant B
    for (int j = std::max(0, i - 2); j < i; ++j) a(i, j) = a(j, i) = unit(rng);
    a(i, i) = 2 * unit(rng);
    if (i > 0) b(i, i - 1) = b(i - 1, i) = 0.3 * unit(rng);
    b(i, i) = 2 + unit(rng);
  }
  NullProgress progress;
  vr::EigenSolution s = vr::largest_generalized_eigenvector(a.sparseView(), b.sparseView(), progress);
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> dense(a, b);
  EXPECT_NEAR(s.eigenvalue, dense.eigenvalues()[n - 1], 1e-8);
  EXPECT_LT(s.residual, 1e-8);
  EXPECT_NEAR(s.vector.dot(b * s.vector), 1.0, 1e-8);
}

TEST(Reconstruct, SampledSphereGivesAClosedGenusZeroSurfaceWithinOnePercent) {
  PointSet points = sphere_points(2000);
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(points, {}, progress);
  expect_closed_sphere_topology(r.surface);
  EXPECT_LT(mean_radius_error(r.surface), 0.01);
  EXPECT_LT(r.eigen_residual, 1e-6);
  EXPECT_GT(r.steiner_points, 0u);
  EXPECT_LT(r.noise_level, vr::DenoiseOptions{}.noisy_level);  // clean: left as it is
  EXPECT_FALSE(r.denoised);
}

TEST(Reconstruct, NoisyPointsAreDetectedAndDenoisedBeforeTheSolve) {
  PointSet points = sphere_points(8000);  // spacing about 0.03
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 0.02);
  for (auto& p : points.positions)
    for (double& x : p) x += noise(rng);
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(points, {}, progress);
  EXPECT_TRUE(r.denoised);
  EXPECT_GT(r.noise_level, vr::DenoiseOptions{}.noisy_level);
  SurfaceStatistics s = statistics_of(r.surface);
  expect_watertight(s);
  EXPECT_EQ(s.connected_components, 1u);
  ASSERT_TRUE(s.genus.has_value());
  EXPECT_EQ(*s.genus, 0);
  std::size_t outward = 0;
  for (std::size_t i = 0; i < r.oriented_points.size(); ++i) {
    const auto &p = r.oriented_points.positions[i], &n = r.oriented_points.normals[i];
    outward += p[0] * n[0] + p[1] * n[1] + p[2] * n[2] > 0;
  }
  EXPECT_GT(double(outward), 0.99 * double(points.size()));

  vr::ReconstructOptions off;
  off.denoise.mode = vr::Denoising::off;
  vr::Reconstruction raw = vr::reconstruct(points, off, progress);
  EXPECT_FALSE(raw.denoised);
  EXPECT_LT(mean_radius_error(r.surface), 0.5 * mean_radius_error(raw.surface));
}

TEST(Reconstruct, AdaptiveJetsSmoothMoreWhereTheQuadraticFitsAndKeepThinPartsApart) {
  // A noisy sphere (the quadratic fits at every scale) and a thin slab: two
  // parallel noisy planes 3 spacings apart, where a large neighbourhood
  // reaches the other sheet and its fit residual grows.
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 0.015);
  PointSet sphere = sphere_points(6000);  // spacing about 0.04
  for (auto& p : sphere.positions)
    for (double& x : p) x += noise(rng);
  auto sphere_error = [](const std::vector<Point3>& points) {
    double error = 0;
    for (const auto& p : points) error += std::abs(radius_of(p) - 1);
    return error / double(points.size());
  };
  const vr::JetScales one_scale{48, 1.0, 1.2}, adaptive{48, 3.0, 1.2};
  const double single = sphere_error(vr::smooth_by_local_jets(sphere.positions, one_scale));
  const double scaled = sphere_error(vr::smooth_by_local_jets(sphere.positions, adaptive));
  EXPECT_LT(scaled, 0.85 * single);
  EXPECT_LT(scaled, 0.25 * sphere_error(sphere.positions));

  std::vector<Point3> slab;
  std::uniform_real_distribution<double> unit(0, 1);
  std::normal_distribution<double> slab_noise(0, 0.002);
  for (int i = 0; i < 6000; ++i)  // spacing about 0.018 on each sheet
    slab.push_back({unit(rng), unit(rng), (i % 2 ? 0.027 : -0.027) + slab_noise(rng)});
  auto sheet_error = [](const std::vector<Point3>& points) {  // distance to the nearer sheet
    double error = 0;
    for (const auto& p : points) error += std::abs(std::abs(p[2]) - 0.027);
    return error / double(points.size());
  };
  const double slab_single = sheet_error(vr::smooth_by_local_jets(slab, one_scale));
  const double slab_scaled = sheet_error(vr::smooth_by_local_jets(slab, adaptive));
  EXPECT_LT(slab_scaled, 1.2 * slab_single);
  EXPECT_LT(slab_scaled, 0.5 * 0.027);  // the sheets stay apart
}

TEST(Reconstruct, CreaseAwareJetsKeepANoisyCubesEdgesSharper) {
  // Points on the faces of the cube [-1, 1]^3 with noise of about half their
  // spacing. Jets across an edge round it off; refitted with the neighbours on
  // the point's own side, they keep closer to the faces there.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> unit(-1, 1);
  std::normal_distribution<double> noise(0, 0.025);
  std::vector<Point3> cube;
  for (int i = 0; i < 12000; ++i) {  // 2,000 a face: spacing about 0.045
    const int axis = i % 3;
    Point3 p{unit(rng), unit(rng), unit(rng)};
    p[axis] = (i / 3) % 2 ? 1.0 : -1.0;
    for (double& x : p) x += noise(rng);
    cube.push_back(p);
  }
  auto distance_to_cube = [](const Point3& p) {
    double outside = 0, inside = 1;
    for (double x : p) {
      outside += std::pow(std::max(std::abs(x) - 1, 0.0), 2);
      inside = std::min(inside, 1 - std::abs(x));
    }
    return outside > 0 ? std::sqrt(outside) : inside;
  };
  auto near_edges = [](const Point3& p) {  // within 0.2 of an edge
    return (std::abs(p[0]) > 0.8) + (std::abs(p[1]) > 0.8) + (std::abs(p[2]) > 0.8) >= 2;
  };
  auto edge_error = [&](const std::vector<Point3>& points) {
    double error = 0;
    std::size_t count = 0;
    for (std::size_t i = 0; i < points.size(); ++i)
      if (near_edges(cube[i])) error += distance_to_cube(points[i]), ++count;
    return error / double(count);
  };
  vr::JetScales rounding, crease_aware;
  rounding.crease_degrees = 0;
  const double rounded = edge_error(vr::smooth_by_local_jets(cube, rounding));
  const double kept = edge_error(vr::smooth_by_local_jets(cube, crease_aware));
  EXPECT_LT(kept, 0.9 * rounded);  // measured: 0.0058 against 0.0073
  EXPECT_LT(kept, 0.4 * edge_error(cube));
}

TEST(Reconstruct, FittedVerticesMakeTheFacetsStraddleTheSphere) {
  // The mesher's vertices lie on the level set, so its facets are chords
  // inside a sphere; least-squares placement moves the vertices out until the
  // facets straddle it.
  PointSet points = sphere_points(3000);
  NullProgress progress;
  auto signed_error = [](const TriangleMesh& mesh) {  // mean radius - 1 over the facets, by area
    double error = 0, total = 0;
    for (const auto& t : mesh.triangles) {
      const Point3 &a = mesh.positions[t[0]], &b = mesh.positions[t[1]], &c = mesh.positions[t[2]];
      const double area = norm(cross(sub(b, a), sub(c, a)));
      for (double u : {1 / 3., 0.5, 0.25}) {  // along the median from the first corner's opposite edge
        const double v = (1 - u) / 2;
        error += area * (radius_of(add(add(scale(a, u), scale(b, v)), scale(c, v))) - 1);
        total += area;
      }
    }
    return error / total;
  };
  vr::ReconstructOptions on_level_set;
  on_level_set.contouring.vertex_fitting = 0;
  vr::Reconstruction chords = vr::reconstruct(points, on_level_set, progress);
  vr::Reconstruction fitted = vr::reconstruct(points, {}, progress);
  ASSERT_EQ(fitted.contouring, vr::Contouring::surface_mesher);
  ASSERT_EQ(fitted.surface.triangles.size(), chords.surface.triangles.size());  // same mesh, vertices moved
  expect_watertight(statistics_of(fitted.surface));
  EXPECT_EQ(count_self_intersections(fitted.surface, progress), 0u);
  EXPECT_LT(signed_error(chords.surface), -0.005);  // inside
  EXPECT_LT(std::abs(signed_error(fitted.surface)), 0.25 * std::abs(signed_error(chords.surface)));
  EXPECT_LT(mean_radius_error(fitted.surface), mean_radius_error(chords.surface));
}

TEST(Reconstruct, SampledTorusGivesAClosedGenusOneSurface) {
  PointSet points = torus_points(5000, 1.0, 0.4);
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(points, {}, progress);
  EXPECT_EQ(r.contouring, vr::Contouring::surface_mesher);
  SurfaceStatistics s = statistics_of(r.surface);
  EXPECT_TRUE(s.closed);
  EXPECT_TRUE(s.manifold);
  EXPECT_EQ(s.connected_components, 1u);
  ASSERT_TRUE(s.genus.has_value());
  EXPECT_EQ(*s.genus, 1);
  double error = 0;  // distance to the tube's centre circle, against r
  for (const auto& p : r.surface.positions) {
    double ring = std::sqrt(p[0] * p[0] + p[1] * p[1]) - 1.0;
    error += std::abs(std::sqrt(ring * ring + p[2] * p[2]) - 0.4);
  }
  EXPECT_LT(error / double(r.surface.positions.size()), 0.01);
}

// The vertices of a coarse torus lie in rings: sets of four nearly on a
// circle make ill-conditioned circumcentres, whose Voronoi cell moments came
// out as noise (a covariance with an eigenvalue of -1e16). The most
// anisotropic choice preferred it, the operator lost definiteness, and the
// eigen-solver failed with an internal error. Found by a random sweep at
// these scales.
TEST(Reconstruct, SymmetricRingsOfPointsDoNotBreakTheTensors) {
  for (double scale : {0.85705037994697342, 1.0}) {
    SCOPED_TRACE(scale);
    PointSet points;
    for (const Point3& p : fixtures::torus(11, 5).positions) points.positions.push_back({p[0] * scale, p[1] * scale, p[2] * scale});
    NullProgress progress;
    vr::Reconstruction r = vr::reconstruct(points, {}, progress);
    SurfaceStatistics s = statistics_of(r.surface);
    EXPECT_TRUE(s.closed && s.manifold);
    EXPECT_LT(r.eigen_residual, 1e-6);
  }
}

// A UV sphere's vertices are cospherical, and each ring of them coplanar:
// the Delaunay complex then has flat cells with no circumcentre, which the
// refinement must pass over (a fuzzer found CGAL's assertion on them in a
// build with assertions on; without them the division by zero gave an
// infinite centre that happened to be skipped).
TEST(Reconstruct, TheVerticesOfAUvSphereGiveAClosedSphere) {
  PointSet points;
  points.positions = fixtures::uv_sphere(6, 8).positions;
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(points, {}, progress);
  expect_closed_sphere_topology(r.surface);
}

// The surface mesher refines in the order of handle sets: with handles
// ordered by address, a job's surface depended on what the process had
// allocated before it.
TEST(Reconstruct, TheSameInputGivesTheSameSurfaceWhateverRanBefore) {
  PointSet points = torus_points(3000, 1.0, 0.4, 7);
  NullProgress progress;
  const vr::Reconstruction first = vr::reconstruct(points, {}, progress);
  ASSERT_EQ(first.contouring, vr::Contouring::surface_mesher);
  for (int round = 0; round < 3; ++round) {
    // Leave the heap in a different state: blocks of assorted sizes, every other one kept.
    std::vector<std::vector<char>> kept;
    for (int i = 0; i < 4000; ++i) {
      std::vector<char> block(std::size_t(16 + (i * 37 + round * 11) % 700));
      if (i % 2) kept.push_back(std::move(block));
    }
    const vr::Reconstruction again = vr::reconstruct(points, {}, progress);
    ASSERT_EQ(again.surface.triangles.size(), first.surface.triangles.size()) << "round " << round;
    EXPECT_EQ(again.surface.positions, first.surface.positions) << "round " << round;
    EXPECT_EQ(again.surface.triangles, first.surface.triangles) << "round " << round;
  }
}

TEST(Reconstruct, NestedSpheresSeparateIntoTwoSurfacesWithDataFitting) {
  PointSet outer = sphere_points(2400, 1.0, 1), inner = sphere_points(600, 0.5, 2);
  PointSet points = outer;
  points.positions.insert(points.positions.end(), inner.positions.begin(), inner.positions.end());
  vr::ReconstructOptions options;
  options.energy.data_fit = 10;
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(points, options, progress);
  SurfaceStatistics s = statistics_of(r.surface);
  EXPECT_TRUE(s.closed);
  EXPECT_TRUE(s.manifold);
  EXPECT_EQ(s.connected_components, 2u);
  std::size_t near_inner = 0, near_outer = 0;
  for (const auto& p : r.surface.positions) {
    double radius = radius_of(p);
    near_inner += std::abs(radius - 0.5) < 0.05;
    near_outer += std::abs(radius - 1.0) < 0.05;
  }
  EXPECT_GT(near_inner, 0u);
  EXPECT_GT(near_outer, 0u);
  EXPECT_GT(double(near_inner + near_outer), 0.95 * double(r.surface.positions.size()));
}

TEST(Reconstruct, MarchingTetrahedraIsTheFastClosedAlternative) {
  vr::ReconstructOptions options;
  options.contouring.method = vr::Contouring::marching_tetrahedra;
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(sphere_points(2000), options, progress);
  EXPECT_EQ(r.contouring, vr::Contouring::marching_tetrahedra);
  SurfaceStatistics s = statistics_of(r.surface);
  expect_watertight(s);
  ASSERT_TRUE(s.volume.has_value());
  EXPECT_GT(*s.volume, 0);
}

TEST(Reconstruct, TenPercentOutliersStillGiveAClosedSurfaceAroundTheSphere) {
  PointSet points = sphere_points(2000);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> box(-1.5, 1.5);
  for (int i = 0; i < 200; ++i) points.positions.push_back({box(rng), box(rng), box(rng)});
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(points, {}, progress);
  SurfaceStatistics s = statistics_of(r.surface);
  expect_watertight(s);
  std::size_t on_sphere = 0;
  for (const auto& p : r.surface.positions) on_sphere += std::abs(radius_of(p) - 1) < 0.1;
  EXPECT_GT(double(on_sphere), 0.5 * double(r.surface.positions.size()));
}

TEST(Reconstruct, LargeInputsSolveOnRepresentativesAndKeepEveryPoint) {
  PointSet points = sphere_points(6000);
  vr::ReconstructOptions options;
  options.max_solve_points = 1500;
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(points, options, progress);
  EXPECT_LE(r.solve_points, 1500u);
  EXPECT_GT(r.solve_points, 500u);
  SurfaceStatistics s = statistics_of(r.surface);
  EXPECT_TRUE(s.closed);
  ASSERT_TRUE(s.genus.has_value());
  EXPECT_EQ(*s.genus, 0);
  // About 120 vertices (the criteria follow the representatives' spacing):
  // flat facets that size stand 1.6% off the sphere at their centres.
  EXPECT_LT(mean_radius_error(r.surface), 0.015);
  ASSERT_EQ(r.oriented_points.size(), points.size());  // every point gets an oriented normal
  std::size_t outward = 0;
  for (std::size_t i = 0; i < r.oriented_points.size(); ++i) {
    const auto &p = r.oriented_points.positions[i], &n = r.oriented_points.normals[i];
    outward += p[0] * n[0] + p[1] * n[1] + p[2] * n[2] > 0.8;
  }
  EXPECT_EQ(outward, points.size());
}

TEST(Reconstruct, OrientedNormalsOfASphereSamplePointOutwards) {
  PointSet points = sphere_points(2000);
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(points, {}, progress);
  ASSERT_EQ(r.oriented_points.size(), points.size());
  for (std::size_t i = 0; i < r.oriented_points.size(); ++i) {
    const auto &p = r.oriented_points.positions[i], &n = r.oriented_points.normals[i];
    EXPECT_GT(p[0] * n[0] + p[1] * n[1] + p[2] * n[2], 0.8) << "point " << i;
  }
}

// The normals are the gradient of f averaged over the tetrahedra around each
// point by solid angle: the tetrahedra along the surface count as much as the
// large ones reaching inside. Mean error 3.3 degrees (6.3 weighted by volume).
TEST(Reconstruct, OrientedNormalsOfASparseTorusFollowItsSurface) {
  const double R = 1.0, r = 0.35;
  PointSet points = torus_points(1500, R, r, 4);
  NullProgress progress;
  vr::Reconstruction result = vr::reconstruct(points, {}, progress);
  ASSERT_EQ(result.oriented_points.size(), points.size());
  double degrees = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const auto& p = result.oriented_points.positions[i];
    const double ring = std::hypot(p[0], p[1]);
    const Vector3 truth{p[0] - R * p[0] / ring, p[1] - R * p[1] / ring, p[2]};  // from the tube's centre line
    const double cosine = dot(result.oriented_points.normals[i], truth) / norm(truth);
    EXPECT_GT(cosine, 0) << "point " << i;
    degrees += std::acos(std::clamp(cosine, -1.0, 1.0)) * 180 / M_PI;
  }
  EXPECT_LT(degrees / double(points.size()), 4.5);
}

TEST(Reconstruct, DuplicatePointsAreMergedNotFatal) {
  PointSet points = sphere_points(1000);
  PointSet doubled = points;
  doubled.positions.insert(doubled.positions.end(), points.positions.begin(), points.positions.end());
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(doubled, {}, progress);
  EXPECT_EQ(r.distinct_points, 1000u);
  EXPECT_TRUE(statistics_of(r.surface).closed);
}

TEST(Reconstruct, BadInputsAreRefusedWithPreciseErrors) {
  auto code_of = [](const PointSet& points) {
    try {
      vr::check_points(points);
    } catch (const InputError& e) {
      return e.code() + (e.where().element ? ":" + std::to_string(*e.where().element) : "");
    }
    return std::string("accepted");
  };
  EXPECT_EQ(code_of(PointSet{}), "too_few_points");
  PointSet few = sphere_points(5);
  EXPECT_EQ(code_of(few), "too_few_points");
  PointSet same;
  same.positions.assign(100, Point3{1, 2, 3});
  EXPECT_EQ(code_of(same), "too_few_points");
  PointSet nan = sphere_points(100);
  nan.positions[42][1] = std::nan("");
  EXPECT_EQ(code_of(nan), "non_finite:42");
  PointSet infinite = sphere_points(100);
  infinite.positions[7][0] = INFINITY;
  EXPECT_EQ(code_of(infinite), "non_finite:7");
  PointSet plane;
  for (int i = 0; i < 100; ++i) plane.positions.push_back({double(i % 10), double(i / 10), 0});
  EXPECT_EQ(code_of(plane), "degenerate_points");
  PointSet line;
  for (int i = 0; i < 100; ++i) line.positions.push_back({double(i), 2.0 * i, -double(i)});
  EXPECT_EQ(code_of(line), "degenerate_points");
  // One point far away makes a sphere look like a line; the message says so.
  PointSet outlier = sphere_points(100);
  outlier.positions.push_back({1e20, 0, 0});
  try {
    vr::check_points(outlier);
    ADD_FAILURE() << "a sphere with a point at 1e20 was accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "degenerate_points");
    EXPECT_NE(std::string(e.what()).find("far from the others"), std::string::npos) << e.what();
  }
  PointSet wrong_normals = sphere_points(100);
  wrong_normals.normals.resize(3);
  EXPECT_EQ(code_of(wrong_normals), "bad_normals");
  EXPECT_EQ(code_of(sphere_points(100)), "accepted");

  vr::ReconstructOptions use_normals;
  use_normals.use_input_normals = true;
  try {
    vr::check_points(sphere_points(100), use_normals);
    ADD_FAILURE() << "use_input_normals without normals was accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "missing_normals");
  }
  NullProgress progress;
  EXPECT_THROW(vr::reconstruct(sphere_points(100), use_normals, progress), InputError);

  vr::ReconstructOptions huge_jets;
  huge_jets.denoise.scales = {512, 8.0, 1.2};
  try {
    vr::check_points(sphere_points(100), huge_jets);
    ADD_FAILURE() << "4096-neighbour jets were accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "invalid_parameter");
    EXPECT_NE(std::string(e.what()).find("4096"), std::string::npos) << e.what();
  }
}

TEST(Reconstruct, HugeCoordinateOffsetsDoNotChangeTheTopology) {
  PointSet points = sphere_points(1500);
  for (auto& p : points.positions) p = {p[0] * 1e-3 + 1e6, p[1] * 1e-3 - 1e6, p[2] * 1e-3};
  NullProgress progress;
  vr::Reconstruction r = vr::reconstruct(points, {}, progress);
  SurfaceStatistics s = statistics_of(r.surface);
  EXPECT_TRUE(s.closed);
  ASSERT_TRUE(s.genus.has_value());
  EXPECT_EQ(*s.genus, 0);
}
