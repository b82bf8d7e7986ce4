#include <gtest/gtest.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <sstream>

#include "common/progress.h"
#include "fixtures/shapes.h"
#include "mesh/convert.h"
#include "mesh/io.h"
#include "mesh/statistics.h"
#include "mesh/validate.h"
#include "mesh/vector_math.h"

namespace varimesh {
namespace {

SurfaceStatistics stats(const PolygonMesh& mesh, bool self_intersections = true) {
  NullProgress progress;
  return surface_statistics(mesh, {.self_intersections = self_intersections}, progress);
}

std::size_t self_intersections(const PolygonMesh& mesh) {
  NullProgress progress;
  return count_self_intersections(triangulate(mesh), progress);
}

std::size_t total(const Histogram& h) {
  std::size_t sum = 0;
  for (std::size_t c : h.counts) sum += c;
  return sum;
}

// Answers cancel_requested() with false for the first `allowed` polls, then true.
class CancelAfter final : public Progress {
 public:
  explicit CancelAfter(std::size_t allowed) : allowed_(allowed) {}
  void report(std::string_view, double, const Figures&) override {}
  bool cancel_requested() const override { return ++polls_ > allowed_; }
  std::size_t polls() const { return polls_; }

 private:
  std::size_t allowed_;
  mutable std::atomic<std::size_t> polls_{0};
};

TEST(SurfaceStatistics, UnitCube) {
  const SurfaceStatistics s = stats(fixtures::unit_cube());
  EXPECT_EQ(s.vertices, 8u);
  EXPECT_EQ(s.unused_vertices, 0u);
  EXPECT_EQ(s.faces, 12u);
  EXPECT_EQ(s.edges, 18u);
  EXPECT_EQ(s.triangles, 12u);
  EXPECT_EQ(s.quads + s.other_polygons, 0u);
  EXPECT_EQ(s.connected_components, 1u);
  EXPECT_EQ(s.boundary_edges, 0u);
  EXPECT_EQ(s.boundary_loops, 0u);
  EXPECT_EQ(s.euler_characteristic, 2);
  ASSERT_TRUE(s.genus.has_value());
  EXPECT_EQ(*s.genus, 0);
  EXPECT_TRUE(s.closed);
  EXPECT_TRUE(s.manifold);
  EXPECT_TRUE(s.oriented);
  ASSERT_TRUE(s.self_intersections.has_value());
  EXPECT_EQ(*s.self_intersections, 0u);
  EXPECT_EQ(s.bbox_min, (Point3{0, 0, 0}));
  EXPECT_EQ(s.bbox_max, (Point3{1, 1, 1}));
  EXPECT_NEAR(s.bbox_diagonal, std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(s.area, 6.0, 1e-12);
  ASSERT_TRUE(s.volume.has_value());
  EXPECT_NEAR(*s.volume, 1.0, 1e-12);
}

TEST(SurfaceStatistics, RightIsoscelesTriangleQuality) {
  const SurfaceStatistics s = stats(fixtures::unit_cube(), false);
  EXPECT_FALSE(s.self_intersections.has_value());
  EXPECT_NEAR(s.min_angle, 45.0, 1e-9);
  EXPECT_NEAR(s.max_angle, 90.0, 1e-9);
  EXPECT_NEAR(s.mean_min_angle, 45.0, 1e-9);
  const double aspect = (std::sqrt(2.0) + 1) / std::sqrt(3.0);  // longest * perimeter / (4 sqrt3 area)
  EXPECT_NEAR(s.max_aspect_ratio, aspect, 1e-9);
  EXPECT_NEAR(s.mean_aspect_ratio, aspect, 1e-9);
  EXPECT_EQ(s.min_angle_histogram.low, 0);
  EXPECT_EQ(s.min_angle_histogram.high, 60);
  ASSERT_EQ(s.min_angle_histogram.counts.size(), 12u);
  EXPECT_EQ(s.min_angle_histogram.counts[9], 12u);  // [45, 50)
  EXPECT_EQ(s.aspect_ratio_histogram.low, 1);
  EXPECT_EQ(s.aspect_ratio_histogram.high, 10);
  ASSERT_EQ(s.aspect_ratio_histogram.counts.size(), 9u);
  EXPECT_EQ(s.aspect_ratio_histogram.counts[0], 12u);
}

TEST(SurfaceStatistics, EquilateralTriangleHasAspectRatioOne) {
  PolygonMesh mesh;
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0.5, std::sqrt(3.0) / 2, 0}};
  const Index face[3] = {0, 1, 2};
  mesh.add_face(face, 3);
  const SurfaceStatistics s = stats(mesh);
  EXPECT_NEAR(s.min_angle, 60.0, 1e-9);
  EXPECT_NEAR(s.max_aspect_ratio, 1.0, 1e-12);
  EXPECT_EQ(s.min_angle_histogram.counts[11], 1u);  // 60 falls in the last bin
  EXPECT_EQ(s.boundary_loops, 1u);
  EXPECT_EQ(*s.genus, 0);
}

TEST(SurfaceStatistics, QuadCubeCountsPolygons) {
  const SurfaceStatistics s = stats(fixtures::unit_cube_quads());
  EXPECT_EQ(s.faces, 6u);
  EXPECT_EQ(s.quads, 6u);
  EXPECT_EQ(s.edges, 12u);
  EXPECT_EQ(s.euler_characteristic, 2);
  EXPECT_EQ(*s.genus, 0);
  EXPECT_NEAR(s.area, 6.0, 1e-12);
  EXPECT_NEAR(*s.volume, 1.0, 1e-12);
  EXPECT_EQ(total(s.min_angle_histogram), 12u);  // quality is over fan triangles
}

TEST(SurfaceStatistics, SphereIsClosedGenusZero) {
  const SurfaceStatistics s = stats(fixtures::uv_sphere(16, 24));
  EXPECT_EQ(s.vertices, 2u + 15 * 24);
  EXPECT_EQ(s.faces, 2u * 15 * 24);
  EXPECT_EQ(s.euler_characteristic, 2);
  EXPECT_EQ(*s.genus, 0);
  EXPECT_TRUE(s.closed && s.manifold && s.oriented);
  EXPECT_EQ(*s.self_intersections, 0u);
  const double pi = std::numbers::pi;
  EXPECT_LT(*s.volume, 4 * pi / 3);  // inscribed polyhedron
  EXPECT_GT(*s.volume, 0.95 * 4 * pi / 3);
  EXPECT_LT(s.area, 4 * pi);
  EXPECT_GT(s.area, 0.97 * 4 * pi);
}

TEST(SurfaceStatistics, TorusHasGenusOne) {
  const SurfaceStatistics s = stats(fixtures::torus(24, 12));
  EXPECT_EQ(s.euler_characteristic, 0);
  ASSERT_TRUE(s.genus.has_value());
  EXPECT_EQ(*s.genus, 1);
  EXPECT_TRUE(s.closed);
  EXPECT_EQ(*s.self_intersections, 0u);
  const double pi = std::numbers::pi;
  EXPECT_NEAR(*s.volume, 2 * pi * pi * 2.0 * 0.25, 0.1 * 2 * pi * pi * 2.0 * 0.25);
}

TEST(SurfaceStatistics, DoubleTorusHasGenusTwo) {
  const SurfaceStatistics s = stats(fixtures::double_torus());
  EXPECT_EQ(s.euler_characteristic, -2);
  EXPECT_EQ(*s.genus, 2);
  EXPECT_TRUE(s.closed && s.manifold && s.oriented);
  EXPECT_NEAR(*s.volume, 13.0, 1e-12);
  EXPECT_EQ(*s.self_intersections, 0u);
}

TEST(SurfaceStatistics, CubeWithHoleHasOneBoundaryLoop) {
  const SurfaceStatistics s = stats(fixtures::cube_with_hole());
  EXPECT_FALSE(s.closed);
  EXPECT_TRUE(s.manifold);
  EXPECT_TRUE(s.oriented);
  EXPECT_EQ(s.boundary_edges, 4u);
  EXPECT_EQ(s.boundary_loops, 1u);
  EXPECT_EQ(s.euler_characteristic, 1);
  EXPECT_EQ(*s.genus, 0);
  EXPECT_FALSE(s.volume.has_value());
  EXPECT_NEAR(s.area, 5.0, 1e-12);
}

TEST(SurfaceStatistics, OpenCylinderHasTwoBoundaryLoops) {
  const SurfaceStatistics s = stats(fixtures::open_cylinder(16, 3));
  EXPECT_EQ(s.boundary_edges, 32u);
  EXPECT_EQ(s.boundary_loops, 2u);
  EXPECT_EQ(s.euler_characteristic, 0);
  EXPECT_EQ(*s.genus, 0);
}

TEST(SurfaceStatistics, NonManifoldFan) {
  const PolygonMesh mesh = fixtures::non_manifold_fan();
  const SurfaceStatistics s = stats(mesh);
  EXPECT_FALSE(s.manifold);
  EXPECT_FALSE(s.closed);
  EXPECT_FALSE(s.genus.has_value());
  EXPECT_EQ(s.connected_components, 1u);
  EXPECT_EQ(s.edges, 7u);
  EXPECT_EQ(s.boundary_edges, 6u);
  EXPECT_EQ(*s.self_intersections, 0u);

  const ValidationReport report = validate(mesh);
  ASSERT_FALSE(report.findings.empty());
  EXPECT_EQ(report.findings[0].code, "non_manifold_edge");
}

TEST(SurfaceStatistics, CubesTouchingAtAVertex) {
  const PolygonMesh mesh = fixtures::cubes_touching_at_vertex();
  const SurfaceStatistics s = stats(mesh);
  EXPECT_FALSE(s.manifold);
  EXPECT_TRUE(s.closed);
  EXPECT_TRUE(s.oriented);
  EXPECT_FALSE(s.genus.has_value());
  EXPECT_EQ(s.vertices, 15u);
  EXPECT_EQ(s.connected_components, 2u);
  EXPECT_EQ(s.euler_characteristic, 15 - 36 + 24);
  EXPECT_NEAR(*s.volume, 2.0, 1e-12);
  EXPECT_EQ(*s.self_intersections, 0u);

  const ValidationReport report = validate(mesh);
  ASSERT_EQ(report.findings.size(), 1u);
  EXPECT_EQ(report.findings[0].code, "non_manifold_vertex");
}

TEST(SurfaceStatistics, FlippedFaceBreaksOrientation) {
  const PolygonMesh mesh = fixtures::cube_with_flipped_face();
  const SurfaceStatistics s = stats(mesh);
  EXPECT_FALSE(s.oriented);
  EXPECT_TRUE(s.manifold);
  EXPECT_TRUE(s.closed);
  EXPECT_FALSE(s.genus.has_value());
  EXPECT_FALSE(s.volume.has_value());

  const ValidationReport report = validate(mesh);
  ASSERT_FALSE(report.findings.empty());
  EXPECT_EQ(report.findings[0].code, "inconsistent_orientation");
  EXPECT_EQ(report.findings[0].message.rfind("faces 0 and ", 0), 0u);
}

TEST(SurfaceStatistics, TwoComponentsSumTheirGenus) {
  PolygonMesh mesh = fixtures::torus(12, 8);
  const PolygonMesh sphere = fixtures::uv_sphere(6, 8, 0.5);
  const auto base = Index(mesh.positions.size());
  mesh.positions.insert(mesh.positions.end(), sphere.positions.begin(), sphere.positions.end());
  for (std::size_t f = 0; f < sphere.face_count(); ++f) {
    Index face[3];
    for (int k = 0; k < 3; ++k) face[k] = sphere.face(f)[k] + base;
    mesh.add_face(face, 3);
  }
  const SurfaceStatistics s = stats(mesh, false);
  EXPECT_EQ(s.connected_components, 2u);
  EXPECT_EQ(s.euler_characteristic, 2);
  EXPECT_EQ(*s.genus, 1);  // 1 + 0, although chi = 2 would suggest genus 0 for one piece
}

TEST(SurfaceStatistics, UnusedVerticesStayOutOfCountsAndBox) {
  PolygonMesh mesh = fixtures::unit_cube();
  mesh.positions.push_back({10, 10, 10});
  const SurfaceStatistics s = stats(mesh, false);
  EXPECT_EQ(s.vertices, 8u);
  EXPECT_EQ(s.unused_vertices, 1u);
  EXPECT_EQ(s.bbox_max, (Point3{1, 1, 1}));
  EXPECT_EQ(s.euler_characteristic, 2);
}

TEST(SurfaceStatistics, PointSetHasOnlyCountAndBox) {
  PolygonMesh points;
  points.positions = {{0, 0, 0}, {1, 2, 3}, {-1, 0, 1}};
  const SurfaceStatistics s = stats(points);
  EXPECT_EQ(s.vertices, 3u);
  EXPECT_EQ(s.faces, 0u);
  EXPECT_EQ(s.connected_components, 0u);
  EXPECT_EQ(s.euler_characteristic, 0);
  EXPECT_FALSE(s.genus.has_value());
  EXPECT_FALSE(s.closed);
  EXPECT_FALSE(s.self_intersections.has_value());
  EXPECT_EQ(s.bbox_min, (Point3{-1, 0, 0}));
  EXPECT_EQ(s.bbox_max, (Point3{1, 2, 3}));
  EXPECT_NEAR(s.bbox_diagonal, std::sqrt(4.0 + 4 + 9), 1e-12);
  EXPECT_EQ(s.area, 0);
}

TEST(SurfaceStatistics, DegenerateTriangleKeepsAspectRatioFinite) {
  PolygonMesh mesh = fixtures::unit_cube();
  mesh.positions.insert(mesh.positions.end(), {{2, 0, 0}, {3, 0, 0}, {4, 0, 0}});
  const Index line[3] = {8, 9, 10};
  mesh.add_face(line, 3);
  const SurfaceStatistics s = stats(mesh, false);
  EXPECT_EQ(s.min_angle, 0);
  EXPECT_NEAR(s.max_angle, 180, 1e-9);
  EXPECT_TRUE(std::isfinite(s.max_aspect_ratio));
  EXPECT_EQ(s.aspect_ratio_histogram.counts.back(), 1u);
  EXPECT_EQ(s.min_angle_histogram.counts[0], 1u);
}

// Reference counts from CGAL::Polygon_mesh_processing::self_intersections on
// the same fixtures (a one-off program; the test does not compile PMP).
TEST(SelfIntersections, MatchesCgalOnFixtures) {
  EXPECT_EQ(self_intersections(fixtures::interpenetrating_cubes()), 15u);
  EXPECT_EQ(self_intersections(fixtures::folded_sheet()), 1u);
  EXPECT_EQ(self_intersections(fixtures::triangles_crossing_at_vertex()), 1u);
  EXPECT_EQ(self_intersections(fixtures::uv_sphere(24, 32)), 0u);
  EXPECT_EQ(self_intersections(fixtures::torus(32, 16)), 0u);
  EXPECT_EQ(self_intersections(fixtures::cubes_touching_at_vertex()), 0u);
}

TEST(SelfIntersections, InterpenetratingCubesInStatistics) {
  const SurfaceStatistics s = stats(fixtures::interpenetrating_cubes());
  ASSERT_TRUE(s.self_intersections.has_value());
  EXPECT_GT(*s.self_intersections, 0u);
  EXPECT_EQ(s.connected_components, 2u);
}

TEST(SelfIntersections, DuplicateFaceAndDegenerateFace) {
  PolygonMesh mesh = fixtures::unit_cube();
  const Index copy[3] = {mesh.face(0)[0], mesh.face(0)[2], mesh.face(0)[1]};
  mesh.add_face(copy, 3);  // the same triangle again, reversed: overlaps face 0
  EXPECT_GE(self_intersections(mesh), 1u);

  PolygonMesh flat = fixtures::unit_cube();
  flat.positions.insert(flat.positions.end(), {{0.2, 0.2, 0}, {0.5, 0.5, 0}, {0.8, 0.8, 0}});
  const Index sliver[3] = {8, 9, 10};  // collinear, inside the bottom face: skipped
  flat.add_face(sliver, 3);
  EXPECT_EQ(self_intersections(flat), 0u);
}

TEST(SelfIntersections, CancelledBeforeStart) {
  CancelAfter progress(0);
  EXPECT_THROW(count_self_intersections(triangulate(fixtures::unit_cube()), progress), Cancelled);
}

TEST(SelfIntersections, CancelledDuringTheSweep) {
  const TriangleMesh sphere = triangulate(fixtures::uv_sphere(200, 200));
  CancelAfter counting(std::size_t(-1) / 2);
  EXPECT_EQ(count_self_intersections(sphere, counting), 0u);
  // Without intersections the callback still runs for every pair of neighbours.
  EXPECT_GT(counting.polls(), 50u);

  CancelAfter progress(counting.polls() / 2);
  EXPECT_THROW(count_self_intersections(sphere, progress), Cancelled);
}

TEST(SurfaceStatistics, CancelledStatistics) {
  CancelAfter progress(0);
  EXPECT_THROW(surface_statistics(fixtures::uv_sphere(200, 200), {}, progress), Cancelled);
}


// ---- tetrahedra

TetStatistics tet_stats(const TetMesh& mesh) {
  NullProgress progress;
  return tet_statistics(mesh, progress);
}

const double kRegularDihedral = std::acos(1.0 / 3) * 180 / std::numbers::pi;  // 70.53

TEST(TetStatistics, RegularTetrahedron) {
  const TetStatistics s = tet_stats(fixtures::regular_tetrahedron());
  EXPECT_EQ(s.vertices, 4u);
  EXPECT_EQ(s.tetrahedra, 1u);
  EXPECT_NEAR(s.min_dihedral, kRegularDihedral, 1e-9);
  EXPECT_NEAR(s.max_dihedral, kRegularDihedral, 1e-9);
  EXPECT_NEAR(s.mean_dihedral, kRegularDihedral, 1e-9);
  ASSERT_EQ(s.dihedral_histogram.counts.size(), 18u);
  EXPECT_EQ(s.dihedral_histogram.counts[7], 6u);  // [70, 80)
  EXPECT_NEAR(s.min_radius_ratio, 1.0, 1e-12);
  EXPECT_NEAR(s.mean_radius_ratio, 1.0, 1e-12);
  ASSERT_EQ(s.radius_ratio_histogram.counts.size(), 10u);
  EXPECT_EQ(s.radius_ratio_histogram.counts[9], 1u);
  EXPECT_EQ(s.dihedral_below_15, 0u);
  EXPECT_EQ(s.inverted_tetrahedra, 0u);
  EXPECT_NEAR(s.volume, 8.0 / 3, 1e-12);  // edge 2 sqrt(2): a^3 / (6 sqrt(2))
}

TEST(TetStatistics, CubeInFiveTets) {
  const TetStatistics s = tet_stats(fixtures::cube_tets());
  EXPECT_EQ(s.tetrahedra, 5u);
  EXPECT_NEAR(s.volume, 1.0, 1e-12);
  EXPECT_EQ(s.inverted_tetrahedra, 0u);
  // Corner tets: three right dihedrals and three of atan(sqrt 2) = 54.74 degrees.
  EXPECT_NEAR(s.min_dihedral, std::atan(std::sqrt(2.0)) * 180 / std::numbers::pi, 1e-9);
  EXPECT_NEAR(s.max_dihedral, 90.0, 1e-9);
  EXPECT_EQ(s.dihedral_histogram.counts[9], 12u);  // the 90 degree ones, [90, 100)
}

TEST(TetStatistics, SliverHasTinyDihedralAndRadiusRatio) {
  const TetStatistics s = tet_stats(fixtures::sliver_tet());
  EXPECT_LT(s.min_dihedral, 5.0);
  EXPECT_GT(s.max_dihedral, 170.0);
  EXPECT_EQ(s.dihedral_below_5, 1u);
  EXPECT_EQ(s.dihedral_below_10, 1u);
  EXPECT_EQ(s.dihedral_below_15, 1u);
  EXPECT_LT(s.min_radius_ratio, 0.1);
  EXPECT_EQ(s.radius_ratio_histogram.counts[0], 1u);
}

TEST(TetStatistics, InvertedTetIsCounted) {
  TetMesh mesh = fixtures::cube_tets();
  std::swap(mesh.tets[0][0], mesh.tets[0][1]);
  const TetStatistics s = tet_stats(mesh);
  EXPECT_EQ(s.inverted_tetrahedra, 1u);
  EXPECT_NEAR(s.volume, 1.0, 1e-12);  // the sum of unsigned volumes
}

TEST(TetStatistics, FlatTetHasRatioZeroAndNoNaN) {
  TetMesh mesh;
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  mesh.tets = {{0, 1, 2, 3}};
  const TetStatistics s = tet_stats(mesh);
  EXPECT_EQ(s.min_radius_ratio, 0);
  EXPECT_FALSE(std::isnan(s.mean_dihedral));
  EXPECT_EQ(s.volume, 0);
}

TEST(TetStatistics, EmptyMesh) {
  const TetStatistics s = tet_stats(TetMesh{});
  EXPECT_EQ(s.tetrahedra, 0u);
  EXPECT_EQ(s.min_dihedral, 0);
  EXPECT_EQ(s.dihedral_histogram.counts.size(), 18u);
  EXPECT_EQ(s.radius_ratio_histogram.high, 1);
}

// Many blocks of work: totals and means must not depend on how TBB split them.
TEST(TetStatistics, ManyTetsAreDeterministic) {
  const TetMesh cube = fixtures::cube_tets();
  TetMesh grid;
  constexpr int n = 32;  // 32^3 cubes, 163840 tets: several blocks
  for (int i = 0; i < n * n * n; ++i) {
    const auto base = Index(grid.positions.size());
    for (const Point3& p : cube.positions)
      grid.positions.push_back({p[0] + i % n, p[1] + i / n % n, p[2] + i / (n * n)});
    for (auto t : cube.tets) {
      for (Index& v : t) v += base;
      grid.tets.push_back(t);
    }
  }
  const TetStatistics a = tet_stats(grid), b = tet_stats(grid);
  EXPECT_EQ(a.tetrahedra, 5u * n * n * n);
  EXPECT_NEAR(a.volume, double(n * n * n), 1e-6);
  EXPECT_EQ(a.mean_dihedral, b.mean_dihedral);
  EXPECT_EQ(a.volume, b.volume);
  EXPECT_EQ(a.dihedral_histogram.counts[9], 12u * n * n * n);
}

TEST(TetStatistics, Cancelled) {
  CancelAfter progress(0);
  EXPECT_THROW(tet_statistics(fixtures::cube_tets(), progress), Cancelled);
}

// ---- shared public models (see ../shared/data/README.md)

std::optional<Geometry> read_shared(const std::string& name) {
  const std::filesystem::path path = std::filesystem::path(VARIMESH_SHARED_DATA) / "meshes" / name;
  if (!std::filesystem::exists(path)) return std::nullopt;
  std::ifstream in(path, std::ios::binary);
  std::stringstream bytes;
  bytes << in.rdbuf();
  return read_geometry(bytes.str());
}

struct SharedCase {
  const char* file;
  long genus;
  bool closed;
};

class SharedModels : public testing::TestWithParam<SharedCase> {};

TEST_P(SharedModels, GenusAndClosedness) {
  const auto geometry = read_shared(GetParam().file);
  if (!geometry) GTEST_SKIP() << VARIMESH_SHARED_DATA << " has no " << GetParam().file;
  const SurfaceStatistics s = stats(geometry->surface, false);
  EXPECT_TRUE(s.manifold);
  EXPECT_TRUE(s.oriented);
  EXPECT_EQ(s.closed, GetParam().closed);
  ASSERT_TRUE(s.genus.has_value());
  EXPECT_EQ(*s.genus, GetParam().genus);
  if (s.closed) {
    EXPECT_EQ(s.euler_characteristic, 2 - 2 * GetParam().genus);
    EXPECT_GT(*s.volume, 0);  // outward
  }
  EXPECT_TRUE(validate(geometry->surface).ok());
}

INSTANTIATE_TEST_SUITE_P(Readme, SharedModels,
                         testing::Values(SharedCase{"elephant.off", 3, true},
                                         SharedCase{"bunny.off", 0, true},
                                         SharedCase{"rocker-arm.obj", 1, true},
                                         SharedCase{"eight.off", 2, true},
                                         SharedCase{"double-torus-example.off", 2, true},
                                         SharedCase{"couplingdown.off", 9, true},
                                         SharedCase{"bun_zipper.ply", 0, false}));

TEST(SharedModels, ZipperBunnyHolesAndUnusedVertices) {
  const auto geometry = read_shared("bun_zipper.ply");
  if (!geometry) GTEST_SKIP() << "no bun_zipper.ply";
  const SurfaceStatistics s = stats(geometry->surface, false);
  EXPECT_EQ(s.boundary_loops, 5u);
  EXPECT_EQ(s.boundary_edges, 223u);
  EXPECT_EQ(s.unused_vertices, 1113u);
  EXPECT_EQ(s.vertices + s.unused_vertices, 35947u);
  EXPECT_EQ(s.faces, 69451u);
}

// Counts checked against CGAL PMP::self_intersections (bunny.off has two
// intersecting pairs, which the README does not mention).
TEST(SharedModels, SelfIntersectionsMatchCgal) {
  for (const auto& [file, expected] : {std::pair{"elephant.off", 0u}, std::pair{"bunny.off", 2u},
                                       std::pair{"eight.off", 0u}, std::pair{"fandisk.off", 0u}}) {
    const auto geometry = read_shared(file);
    if (!geometry) GTEST_SKIP() << "no " << file;
    EXPECT_EQ(self_intersections(geometry->surface), expected) << file;
  }
}

// dihedral_range orders the six angles by their cosines and measures only the
// two extremes: the same values as the full measurement, on well-shaped,
// flat and degenerate tetrahedra alike.
TEST(TetStatistics, DihedralRangeMatchesTheFullMeasurement) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> gauss(0, 1);
  for (int trial = 0; trial < 2000; ++trial) {
    TetMesh mesh;
    for (int k = 0; k < 4; ++k) mesh.positions.push_back({gauss(rng), gauss(rng), gauss(rng)});
    if (trial % 4 == 1) mesh.positions[3][2] = 1e-7 * gauss(rng);  // nearly flat: all four near z = 0
    if (trial % 4 == 1)
      for (int k = 0; k < 3; ++k) mesh.positions[k][2] = 0;
    if (trial % 4 == 2) mesh.positions[3] = mesh.positions[0];  // degenerate: two corners coincide
    mesh.tets.push_back({0, 1, 2, 3});
    const TetStatistics s = tet_stats(mesh);
    const auto [lo, hi] = dihedral_range(mesh.positions[0], mesh.positions[1], mesh.positions[2], mesh.positions[3]);
    EXPECT_NEAR(lo, s.min_dihedral, 1e-9) << trial;
    EXPECT_NEAR(hi, s.max_dihedral, 1e-9) << trial;
  }
}


// The distance to a triangle against the nearest of dense samples of it
// (a grid in barycentric coordinates, edges and corners included): from above
// by at most the grid's spacing, and never below the true distance. Triangles
// of every shape, with points in every corner, edge and face region, and
// degenerate ones (a repeated corner, three collinear corners).
TEST(VectorMath, DistanceToTriangleMatchesDenseSamples) {
  std::mt19937 rng(7);
  std::normal_distribution<double> gauss(0, 1);
  auto random_point = [&] { return Point3{gauss(rng), gauss(rng), gauss(rng)}; };
  constexpr int kSteps = 200;
  for (int trial = 0; trial < 300; ++trial) {
    const Point3 a = random_point(), p = random_point();
    Point3 b = random_point(), c = random_point();
    if (trial % 5 == 1) b = a;
    if (trial % 5 == 2) c = add(a, scale(sub(b, a), 0.3));
    if (trial % 5 == 3) c = add(a, scale(sub(b, a), 1e-9));  // c at a
    double nearest = INFINITY;
    for (int i = 0; i <= kSteps; ++i)
      for (int j = 0; i + j <= kSteps; ++j) {
        const double u = double(i) / kSteps, v = double(j) / kSteps;
        const Point3 q = add(a, add(scale(sub(b, a), u), scale(sub(c, a), v)));
        nearest = std::min(nearest, norm(sub(p, q)));
      }
    const double longest = std::max({norm(sub(b, a)), norm(sub(c, b)), norm(sub(a, c))});
    const double d = distance_to_triangle(p, a, b, c);
    EXPECT_LE(d, nearest + 1e-12) << "trial " << trial;
    EXPECT_GE(d, nearest - longest / kSteps) << "trial " << trial;
    EXPECT_LE(squared_distance_to_triangle(p, a, b, c), nearest * nearest + 1e-12) << "trial " << trial;
  }
  // Needles, down to 1e-6 radians at a corner, against the projection onto
  // the plane (or the nearest edge, when the projection falls outside)
  // worked in long double.
  auto reference = [](const Point3& p, const Point3& a, const Point3& b, const Point3& c) {
    using Real = long double;
    auto to = [](const Point3& x, const Point3& y) { return std::array<Real, 3>{Real(y[0]) - x[0], Real(y[1]) - x[1], Real(y[2]) - x[2]}; };
    auto dot3 = [](const std::array<Real, 3>& u, const std::array<Real, 3>& v) { return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]; };
    const auto ab = to(a, b), ac = to(a, c), ap = to(a, p);
    const Real aa = dot3(ab, ab), bb = dot3(ac, ac), ab_ac = dot3(ab, ac), d1 = dot3(ab, ap), d2 = dot3(ac, ap);
    const Real det = aa * bb - ab_ac * ab_ac;
    const Real v = (bb * d1 - ab_ac * d2) / det, w = (aa * d2 - ab_ac * d1) / det;
    if (v >= 0 && w >= 0 && v + w <= 1) {
      const std::array<Real, 3> off{ap[0] - v * ab[0] - w * ac[0], ap[1] - v * ab[1] - w * ac[1], ap[2] - v * ab[2] - w * ac[2]};
      return double(std::sqrt(dot3(off, off)));
    }
    return std::min({distance_to_segment(p, a, b), distance_to_segment(p, b, c), distance_to_segment(p, c, a)});
  };
  double worst = 0;
  for (double angle : {1e-2, 1e-4, 1e-5, 2e-5, 1e-6}) {
    for (int trial = 0; trial < 2000; ++trial) {
      const Point3 a = random_point(), p = random_point();
      const Point3 b = add(a, random_point());
      // c off the line ab by `angle` (radians, seen from a), at 0.2 to 2 times |ab|.
      Vector3 across = cross(sub(b, a), random_point());
      across = scale(across, norm(sub(b, a)) / norm(across));
      const double along = std::uniform_real_distribution<double>(0.2, 2)(rng);
      const Point3 c = add(a, add(scale(sub(b, a), along), scale(across, along * angle)));
      const double longest = std::max({norm(sub(b, a)), norm(sub(c, b)), norm(sub(a, c))});
      worst = std::max(worst, std::abs(distance_to_triangle(p, a, b, c) - reference(p, a, b, c)) / longest);
    }
  }
  EXPECT_LT(worst, 1e-9);  // measured: 3e-15

  // Collinear corners, where rounding leaves the face a sliver of area: the
  // distance is that to the nearest of the three segments.
  int wrong = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    const Point3 a = random_point(), b = random_point(), p = random_point();
    const Point3 c = add(a, scale(sub(b, a), std::uniform_real_distribution<double>(-2, 2)(rng)));
    const double nearest = std::min({distance_to_segment(p, a, b), distance_to_segment(p, b, c), distance_to_segment(p, c, a)});
    if (!(std::abs(distance_to_triangle(p, a, b, c) - nearest) <= 1e-9 * (1 + nearest))) ++wrong;
  }
  EXPECT_EQ(wrong, 0);
}

}  // namespace
}  // namespace varimesh

