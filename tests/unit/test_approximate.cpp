// Variational Shape Approximation: known answers on generated shapes.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <random>
#include <set>

#include "approximate/approximate.h"
#include "common/error.h"
#include "common/parallel.h"
#include "fixtures/shapes.h"
#include "mesh/adjacency.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/io.h"
#include "mesh/statistics.h"
#include "mesh/validate.h"
#include "mesh/vector_math.h"

namespace varimesh::approximate {
namespace {

TriangleMesh cube_3x3() {
  std::vector<std::array<int, 3>> cells;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) cells.push_back({i, j, k});
  return triangulate(fixtures::voxel_surface(cells));
}

// The unit square as an n x n grid of split quads, heights from `height`;
// cells for which `hole` is true are left out.
template <class Height, class Hole>
TriangleMesh grid(int n, Height height, Hole hole) {
  TriangleMesh m;
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) m.positions.push_back({i / double(n), j / double(n), height()});
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      if (hole(i, j)) continue;
      Index a = i * (n + 1) + j, b = a + 1, c = a + n + 1, d = c + 1;
      m.triangles.push_back({a, c, d});
      m.triangles.push_back({a, d, b});
    }
  return m;
}
TriangleMesh flat_grid(int n) {
  return grid(n, [] { return 0.0; }, [](int, int) { return false; });
}

Approximation run(const TriangleMesh& mesh, std::size_t k, Metric metric = Metric::L21, bool teleportation = true,
                  bool polygons = false) {
  ApproximateOptions o;
  o.partition.proxies = k;
  o.partition.metric = metric;
  o.partition.teleportation = teleportation;
  o.meshing.polygons = polygons;
  NullProgress progress;
  return approximate(mesh, o, progress);
}

void expect_labels_cover_every_face_once(const Approximation& a, std::size_t faces) {
  ASSERT_EQ(a.partition.face_label.size(), faces);
  std::vector<int> size(a.partition.proxies.size(), 0);
  for (Index l : a.partition.face_label) {
    ASSERT_GE(l, 0);
    ASSERT_LT(std::size_t(l), a.partition.proxies.size());
    ++size[l];
  }
  for (int s : size) EXPECT_GT(s, 0);
}

TEST(Approximate, CubeConvergesToItsSixFacesWithZeroEnergy) {
  TriangleMesh cube = cube_3x3();
  Approximation a = run(cube, 6);
  expect_labels_cover_every_face_once(a, cube.triangles.size());
  EXPECT_EQ(a.partition.proxies.size(), 6u);
  EXPECT_NEAR(a.partition.energy, 0.0, 1e-9);
  std::set<std::array<long, 3>> normals;
  for (const auto& p : a.partition.proxies) normals.insert({std::lround(p.normal[0]), std::lround(p.normal[1]), std::lround(p.normal[2])});
  EXPECT_EQ(normals.size(), 6u);
  EXPECT_NEAR(partition_energy(cube, a.partition.face_label, Metric::L21), 0.0, 1e-9);
}

TEST(Approximate, MeshingAConvergedCubeGivesEightVerticesAndTwelveTriangles) {
  TriangleMesh cube = cube_3x3();
  Approximation a = run(cube, 6);
  ASSERT_TRUE(a.meshing);
  const PolygonMesh& m = a.meshing->mesh;
  EXPECT_EQ(m.vertex_count(), 8u);
  EXPECT_EQ(m.face_count(), 12u);
  NullProgress progress;
  SurfaceStatistics s = surface_statistics(m, {}, progress);
  EXPECT_TRUE(s.closed);
  EXPECT_TRUE(s.manifold);
  EXPECT_TRUE(s.oriented);
  EXPECT_NEAR(*s.volume, 27.0, 1e-6);  // corners land exactly on the proxy planes
  EXPECT_EQ(*s.self_intersections, 0u);

  Approximation quads = run(cube, 6, Metric::L21, true, true);
  EXPECT_EQ(quads.meshing->mesh.face_count(), 6u);
  for (std::size_t f = 0; f < 6; ++f) EXPECT_EQ(quads.meshing->mesh.degree(f), 4u);
}

TEST(Approximate, L2AlsoFindsTheCubeFaces) {
  TriangleMesh cube = cube_3x3();
  Approximation a = run(cube, 6, Metric::L2);
  EXPECT_NEAR(a.partition.energy, 0.0, 1e-9);
  EXPECT_EQ(a.meshing->mesh.vertex_count(), 8u);
}

TEST(Approximate, NoisyPlaneKeepsNormalsUp) {
  std::mt19937 random(7);
  std::uniform_real_distribution<double> noise(-0.002, 0.002);
  TriangleMesh plane = grid(30, [&] { return noise(random); }, [](int, int) { return false; });
  for (Metric metric : {Metric::L21, Metric::L2}) {
    Approximation a = run(plane, 4, metric);
    expect_labels_cover_every_face_once(a, plane.triangles.size());
    for (const auto& p : a.partition.proxies) EXPECT_GT(std::abs(p.normal[2]), 0.99);
    ASSERT_TRUE(a.meshing);
    NullProgress progress;
    SurfaceStatistics s = surface_statistics(a.meshing->mesh, {}, progress);
    EXPECT_TRUE(s.manifold);
    EXPECT_EQ(s.boundary_loops, 1u);
    EXPECT_NEAR(s.area, 1.0, 0.01);
    EXPECT_EQ(*s.self_intersections, 0u);
  }
}

TEST(Approximate, PolygonModeMergesAFlatRegionIntoOneConvexPolygon) {
  TriangleMesh plane = flat_grid(12);
  Approximation a = run(plane, 1, Metric::L21, true, true);
  const PolygonMesh& m = a.meshing->mesh;
  ASSERT_EQ(m.face_count(), 1u);
  EXPECT_GE(m.degree(0), 4u);  // the square's corners are anchors
  NullProgress progress;
  EXPECT_NEAR(surface_statistics(m, {}, progress).area, 1.0, 1e-9);
}

TEST(Approximate, ARegionWithAHoleIsMeshedWithItsHole) {
  // A flat square frame: one proxy whose region is an annulus.
  TriangleMesh frame = grid(12, [] { return 0.0; }, [](int i, int j) { return i >= 4 && i < 8 && j >= 4 && j < 8; });
  for (bool polygons : {false, true}) {
    Approximation a = run(frame, 1, Metric::L21, true, polygons);
    NullProgress progress;
    SurfaceStatistics s = surface_statistics(a.meshing->mesh, {}, progress);
    EXPECT_TRUE(s.manifold);
    EXPECT_EQ(s.boundary_loops, 2u);
    EXPECT_NEAR(s.area, 1.0 - 1.0 / 9.0, 1e-9);
    EXPECT_EQ(*s.self_intersections, 0u);
  }
}

TEST(Approximate, CylinderRegionsAlignWithTheAxisUnderL21) {
  TriangleMesh cylinder = triangulate(fixtures::open_cylinder(48, 24));
  Approximation a = run(cylinder, 8);
  expect_labels_cover_every_face_once(a, cylinder.triangles.size());
  for (const auto& p : a.partition.proxies) EXPECT_LT(std::abs(p.normal[2]), 0.05);
  // Each region is a strip along the axis: it spans the full height.
  std::vector<double> low(8, 1e9), high(8, -1e9);
  for (std::size_t f = 0; f < cylinder.triangles.size(); ++f)
    for (Index v : cylinder.triangles[f]) {
      Index r = a.partition.face_label[f];
      low[r] = std::min(low[r], cylinder.positions[v][2]);
      high[r] = std::max(high[r], cylinder.positions[v][2]);
    }
  for (int r = 0; r < 8; ++r) EXPECT_NEAR(high[r] - low[r], 1.0, 1e-9) << r;
}

TEST(Approximate, EnergyNeverIncreasesWithoutTeleportation) {
  for (const TriangleMesh& mesh : {triangulate(fixtures::torus(40, 20)), triangulate(fixtures::uv_sphere(30, 40))}) {
    Approximation a = run(mesh, 24, Metric::L21, false);
    const auto& e = a.partition.energy_per_iteration;
    ASSERT_GE(e.size(), 2u);
    for (std::size_t i = 1; i < e.size(); ++i) EXPECT_LE(e[i], e[i - 1] * (1 + 1e-12)) << i;
    EXPECT_LE(a.partition.energy, e.front());
    expect_labels_cover_every_face_once(a, mesh.triangles.size());
  }
}

// Every region of the partition is one edge-connected piece.
void expect_regions_connected(const TriangleMesh& mesh, const Partition& p) {
  TriangleAdjacency adjacency = build_adjacency(mesh);
  std::vector<int> pieces(p.proxies.size(), 0);
  std::vector<char> reached(mesh.triangles.size(), 0);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    if (reached[f]) continue;
    ++pieces[p.face_label[f]];
    std::vector<Index> stack{Index(f)};
    reached[f] = 1;
    while (!stack.empty()) {
      Index g = stack.back();
      stack.pop_back();
      for (Index h : adjacency.neighbor[g])
        if (h >= 0 && !reached[h] && p.face_label[h] == p.face_label[g]) {
          reached[h] = 1;
          stack.push_back(h);
        }
    }
  }
  for (std::size_t r = 0; r < pieces.size(); ++r) EXPECT_EQ(pieces[r], 1) << "region " << r;
}

// Late Lloyd steps flood only near the faces the last step moved: the
// partition must stay as good as with full floodings, and every region whole.
TEST(Approximate, LocalLloydStepsMatchFullFloodings) {
  int teleports = 0, repairs = 0;
  for (const TriangleMesh& mesh : {triangulate(fixtures::torus(60, 30)), triangulate(fixtures::uv_sphere(40, 60))}) {
    for (std::size_t k : {12u, 60u}) {
      ApproximateOptions o;
      o.partition.proxies = k;
      o.partition.convergence = 0;  // all iterations: most of them are local
      o.build_mesh = false;
      NullProgress progress;
      Approximation local = approximate(mesh, o, progress);
      o.partition.local_lloyd = false;
      Approximation full = approximate(mesh, o, progress);
      expect_labels_cover_every_face_once(local, mesh.triangles.size());
      expect_regions_connected(mesh, local.partition);
      expect_regions_connected(mesh, full.partition);
      EXPECT_LE(local.partition.energy, 1.05 * full.partition.energy) << k;
      EXPECT_EQ(local.partition.proxies.size(), k);
      EXPECT_GT(local.partition.local_floodings, 0) << k;
      EXPECT_EQ(full.partition.local_floodings, 0);
      teleports += local.partition.teleports;
      repairs += local.partition.local_repairs;
    }
  }
  EXPECT_GT(teleports, 0);  // the local floodings after teleportations ran too
  // and a local flooding that cut a region in two, whose cut-off pieces went
  // to their neighbours (the torus at k = 12), left every region whole above
  EXPECT_GT(repairs, 0);
}

TEST(Approximate, ToleranceAddsProxiesUntilReached) {
  TriangleMesh sphere = triangulate(fixtures::uv_sphere(30, 40));
  ApproximateOptions o;
  o.partition.tolerance = 0.01;
  NullProgress progress;
  Approximation a = approximate(sphere, o, progress);
  EXPECT_LE(a.partition.normalized_energy, 0.01);
  EXPECT_GT(a.partition.proxies.size(), 10u);
}

TEST(Approximate, EveryComponentGetsAProxy) {
  PolygonMesh two = fixtures::unit_cube();
  PolygonMesh shifted = fixtures::unit_cube();
  Index offset = Index(two.positions.size());
  for (auto p : shifted.positions) two.positions.push_back({p[0] + 3, p[1], p[2]});
  for (std::size_t f = 0; f < shifted.face_count(); ++f) {
    std::array<Index, 3> t{shifted.face(f)[0] + offset, shifted.face(f)[1] + offset, shifted.face(f)[2] + offset};
    two.add_face(t.data(), 3);
  }
  TriangleMesh mesh = triangulate(two);
  Approximation a = run(mesh, 12);
  EXPECT_EQ(a.components, 2u);
  std::set<Index> first, second;
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) (f < 12 ? first : second).insert(a.partition.face_label[f]);
  EXPECT_EQ(first.size(), 6u);
  EXPECT_EQ(second.size(), 6u);
  EXPECT_EQ(a.meshing->mesh.vertex_count(), 16u);

  try {
    run(mesh, 1);
    FAIL() << "k below the component count must be refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where().field, "params.k");
    EXPECT_NE(std::string(e.what()).find("2 connected components"), std::string::npos);
  }
}

TEST(Approximate, RefusesBadInputs) {
  try {
    run(triangulate(fixtures::non_manifold_fan()), 1);
    FAIL() << "non-manifold input must be refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "non_manifold");
    EXPECT_EQ(e.where().element_kind, "edge");
  }
  try {
    run(cube_3x3(), 100000);
    FAIL() << "k above the face count must be refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where().field, "params.k");
  }
  EXPECT_THROW(run(TriangleMesh{}, 1), InputError);
  // A flipped face: its normal points inwards, and the boundary walks ran off
  // the region (an out-of-bounds read, found by a sanitized sweep of the daemon).
  for (std::size_t k : {1, 2, 6}) {
    try {
      run(triangulate(fixtures::cube_with_flipped_face()), k);
      FAIL() << "inconsistent orientation must be refused, k = " << k;
    } catch (const InputError& e) {
      EXPECT_EQ(e.code(), "inconsistent_orientation");
      EXPECT_EQ(e.where().element_kind, "edge");
    }
  }
  // Coordinates whose squared areas overflow: the partition read freed memory.
  TriangleMesh huge = cube_3x3();
  for (Point3& p : huge.positions)
    for (double& c : p) c *= 1e200;
  try {
    run(huge, 6);
    FAIL() << "coordinates of 1e200 must be refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "coordinate_out_of_range");
    EXPECT_EQ(e.where().element_kind, "vertex");
  }
}

// Closed input, closed and manifold output, or a precise refusal: found by a
// sweep of random shapes and options, where k = 1 on a closed component gave
// an empty mesh, a chord tolerance near the diagonal dropped pillows and left
// holes, and two regions on a torus joined two fans at a vertex.
TEST(Approximate, ClosedInputGivesClosedManifoldOutputOrARefusal) {
  NullProgress progress;
  auto refusal = [&](const TriangleMesh& mesh, std::size_t k) {
    try {
      ApproximateOptions o;
      o.partition.proxies = k;
      approximate(mesh, o, progress);
    } catch (const InputError& e) {
      return e.code() + " @ " + e.where().field;
    }
    return std::string("none");
  };
  EXPECT_EQ(refusal(cube_3x3(), 1), "too_few_proxies @ params.k");
  // Two cubes and k = 2: each closed component gets a single region.
  PolygonMesh two = fixtures::unit_cube();
  PolygonMesh shifted = fixtures::unit_cube();
  for (std::size_t f = 0; f < shifted.face_count(); ++f) {
    std::vector<Index> face(shifted.face(f), shifted.face(f) + shifted.degree(f));
    for (Index& v : face) v += Index(two.positions.size());
    two.add_face(face.data(), face.size());
  }
  for (Point3 p : shifted.positions) two.positions.push_back({p[0] + 3, p[1], p[2]});
  EXPECT_EQ(refusal(triangulate(two), 2), "too_few_proxies @ params.k");
  // A chord tolerance of nearly the diagonal on two regions: meshed again tighter.
  ApproximateOptions coarse;
  coarse.partition.proxies = 2;
  coarse.meshing.chord_tolerance = 0.95;
  const Approximation pillow = approximate(cube_3x3(), coarse, progress);
  SurfaceStatistics s = surface_statistics(pillow.meshing->mesh, {}, progress);
  EXPECT_TRUE(s.closed && s.manifold);
  EXPECT_LT(pillow.meshing->tolerance, 0.95);
  // Few regions on tori: whatever k, a closed manifold mesh or the refusal,
  // and enough regions mesh.
  std::size_t meshed = 0;
  for (std::size_t k : {2, 3, 4, 6, 12}) {
    for (const TriangleMesh& torus : {triangulate(fixtures::torus(8, 6)), triangulate(fixtures::double_torus())}) {
      ApproximateOptions o;
      o.partition.proxies = k;
      o.meshing.polygons = true;
      try {
        const Approximation a = approximate(torus, o, progress);
        SurfaceStatistics t = surface_statistics(a.meshing->mesh, {.self_intersections = false}, progress);
        EXPECT_TRUE(t.closed && t.manifold) << k;
        meshed += k == 12;
      } catch (const InputError& e) {
        EXPECT_EQ(e.code(), "too_few_proxies") << k << ": " << e.what();
      }
    }
  }
  EXPECT_EQ(meshed, 2u);  // both tori at k = 12
  // An assembly of 20 small closed parts at two proxies each (the job kind's
  // default k gives that much): every part meshes, closed.
  TriangleMesh parts;
  for (int i = 0; i < 20; ++i) {
    const Index base = Index(parts.positions.size());
    const double x = 3.0 * i;
    for (Point3 p : std::vector<Point3>{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}}) parts.positions.push_back({p[0] + x, p[1], p[2]});
    for (std::array<Index, 3> t : std::vector<std::array<Index, 3>>{{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}})
      parts.triangles.push_back({base + t[0], base + t[1], base + t[2]});
  }
  ApproximateOptions two_each;
  two_each.partition.proxies = 40;
  const Approximation assembly = approximate(parts, two_each, progress);
  SurfaceStatistics a = surface_statistics(assembly.meshing->mesh, {.self_intersections = false}, progress);
  EXPECT_TRUE(a.closed && a.manifold);
  EXPECT_EQ(assembly.meshing->mesh.positions.size(), 80u);
}

// The double torus at two proxies leaves a curved region the flooding cannot
// triangulate; ear clipping its projection fanned three collinear anchors
// into a zero-area triangle (found by a random sweep at these scales). The
// degenerate triangle's longest edge is flipped with its neighbour's.
TEST(Approximate, NoDegenerateTrianglesWhereARegionIsEarClipped) {
  NullProgress progress;
  for (auto [scale, iterations] : {std::pair{2953.815368171337, 29}, {2.8280474251798415e-06, 9}}) {
    SCOPED_TRACE(scale);
    TriangleMesh mesh = triangulate(fixtures::double_torus());
    for (Point3& p : mesh.positions)
      for (double& x : p) x *= scale;
    ApproximateOptions o;
    o.partition.proxies = 2;
    o.partition.max_iterations = iterations;
    const Approximation a = approximate(mesh, o, progress);
    EXPECT_GT(a.meshing->regions_fallback, 0u);
    EXPECT_GT(a.meshing->degenerate_flips, 0u);  // the degenerate triangle was there, and mended
    const ValidationReport report = validate(a.meshing->mesh);
    EXPECT_EQ(report.zero_area_faces, 0u);
    SurfaceStatistics t = surface_statistics(a.meshing->mesh, {.self_intersections = false}, progress);
    EXPECT_TRUE(t.closed && t.manifold);
  }
}

// A small closed part beside a large one: insertion by error gave the part a
// single region (its error is small because its area is), and the job was
// refused although k left room for two per closed component.
TEST(Approximate, SmallClosedPartsBesideALargeOneGetTwoRegionsEach) {
  NullProgress progress;
  auto assembly = [](int cubes) {
    TriangleMesh m = triangulate(fixtures::uv_sphere(24, 48));
    for (int i = 0; i < cubes; ++i) {
      const TriangleMesh cube = triangulate(fixtures::unit_cube());
      const Index base = Index(m.positions.size());
      for (Point3 p : cube.positions) m.positions.push_back({p[0] * 0.02 + 2 + 0.1 * i, p[1] * 0.02, p[2] * 0.02});
      for (auto t : cube.triangles) m.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
    }
    return m;
  };
  auto run = [&](const TriangleMesh& mesh, std::size_t k, bool teleportation) {
    ApproximateOptions o;
    o.partition.proxies = k;
    o.partition.teleportation = teleportation;
    try {
      const Approximation a = approximate(mesh, o, progress);
      EXPECT_EQ(a.partition.proxies.size(), k);
      SurfaceStatistics t = surface_statistics(a.meshing->mesh, {.self_intersections = false}, progress);
      return std::string(t.closed && t.manifold ? "closed" : "open");
    } catch (const InputError& e) {
      return e.code() + " @ " + e.where().field;
    }
  };
  const TriangleMesh one = assembly(1), five = assembly(5);
  for (bool teleportation : {true, false}) {
    for (std::size_t k : {4u, 10u, 50u}) EXPECT_EQ(run(one, k, teleportation), "closed") << k;
    EXPECT_EQ(run(five, 12, teleportation), "closed");
    // Fewer than two per closed component: the refusal names k.
    EXPECT_EQ(run(one, 3, teleportation), "too_few_proxies @ params.k");
    EXPECT_EQ(run(five, 11, teleportation), "too_few_proxies @ params.k");
  }
  // Under a tolerance one region may meet it; a closed component gets two
  // anyway, a single one too.
  for (const TriangleMesh* mesh : {&one, &five}) {
    const TriangleMesh single = triangulate(fixtures::uv_sphere(8, 16));
    for (const TriangleMesh* m : {mesh, &single}) {
      ApproximateOptions o;
      o.partition.tolerance = 4;
      const Approximation a = approximate(*m, o, progress);
      SurfaceStatistics t = surface_statistics(a.meshing->mesh, {.self_intersections = false}, progress);
      EXPECT_TRUE(t.closed && t.manifold);
      EXPECT_EQ(a.partition.proxies.size(), m == &single ? 2u : m == &one ? 4u : 12u);
    }
  }
}

// Scaling by a power of two scales every area and error exactly: the same
// partition must come out for models 10^24 times larger or smaller (flooding
// keyed errors as floats, which overflowed past 3e38 and left faces
// unlabelled, then read freed memory).
TEST(Approximate, PartitionIsTheSameAtAnyScale) {
  const TriangleMesh unit = triangulate(fixtures::uv_sphere(12, 24));
  for (Metric metric : {Metric::L21, Metric::L2}) {
    ApproximateOptions o;
    o.partition.proxies = 20;
    o.partition.metric = metric;
    NullProgress progress;
    const Approximation reference = approximate(unit, o, progress);
    for (int exponent : {80, -80}) {
      TriangleMesh scaled = unit;
      for (Point3& p : scaled.positions)
        for (double& c : p) c = std::ldexp(c, exponent);
      const Approximation a = approximate(scaled, o, progress);
      EXPECT_EQ(a.partition.face_label, reference.partition.face_label) << exponent;
      EXPECT_EQ(a.meshing->mesh.face_vertices, reference.meshing->mesh.face_vertices) << exponent;
      EXPECT_DOUBLE_EQ(a.partition.normalized_energy, reference.partition.normalized_energy) << exponent;
    }
  }
}

TEST(Approximate, TorusMeshIsClosedAndManifold) {
  TriangleMesh torus = triangulate(fixtures::torus(60, 30));
  for (std::size_t k : {20, 60}) {
    Approximation a = run(torus, k);
    NullProgress progress;
    SurfaceStatistics s = surface_statistics(a.meshing->mesh, {}, progress);
    EXPECT_TRUE(s.closed) << k;
    EXPECT_TRUE(s.manifold) << k;
    EXPECT_EQ(s.genus.value_or(-1), 1) << k;
  }
}

// Models whose regions include annuli that the flooding cannot triangulate:
// the hole-bridging fallback keeps the output closed and manifold.
TEST(Approximate, SharedCadModelsStayClosedAndManifold) {
  const std::filesystem::path shared = VARIMESH_SHARED_DATA;
  if (!std::filesystem::is_directory(shared)) GTEST_SKIP() << shared << " is absent";
  std::size_t anchors_added = 0, regions_fallback = 0;
  for (auto [name, k] : {std::pair<const char*, std::size_t>{"couplingdown.off", 50}, {"anchor_dense.off", 1000}}) {
    std::ifstream in(shared / "meshes" / name, std::ios::binary);
    std::stringstream bytes;
    bytes << in.rdbuf();
    TriangleMesh mesh = triangulate(read_geometry(bytes.str()).surface);
    Approximation a = run(mesh, k);
    anchors_added += a.meshing->anchors_added;
    regions_fallback += a.meshing->regions_fallback;
    NullProgress progress;
    SurfaceStatistics s = surface_statistics(a.meshing->mesh, {.self_intersections = false}, progress);
    EXPECT_TRUE(s.closed) << name;
    EXPECT_TRUE(s.manifold) << name;
    EXPECT_TRUE(validate(a.meshing->mesh).ok()) << name << ": degenerate or inconsistent faces";
  }
  RecordProperty("anchors_added", int(anchors_added));
  RecordProperty("regions_ear_clipped", int(regions_fallback));
}


// A sphere cut into a few large proxies: each region is far from flat, so the
// meshing must add interior anchors until the output is within a few times
// the tolerance, and tighter tolerances must give closer outputs.
TEST(Approximate, CurvedRegionsGetInteriorAnchorsUntilCloseToTheSurface) {
  TriangleMesh sphere = triangulate(fixtures::uv_sphere(40, 80));
  double previous = INFINITY;
  for (double tolerance : {0.02, 0.005}) {
    ApproximateOptions o;
    o.partition.proxies = 8;
    o.meshing.chord_tolerance = tolerance;
    NullProgress progress;
    Approximation a = approximate(sphere, o, progress);
    EXPECT_GT(a.meshing->interior_anchors, 0u) << tolerance;
    TriangleMesh out = triangulate(a.meshing->mesh);
    double hausdorff = surface_distance(out, sphere, progress, 20'000).hausdorff() / (2 * std::sqrt(3.0));
    EXPECT_LT(hausdorff, 3 * tolerance) << tolerance;
    EXPECT_LT(hausdorff, previous) << tolerance;
    previous = hausdorff;
    SurfaceStatistics s = surface_statistics(a.meshing->mesh, {.self_intersections = false}, progress);
    EXPECT_TRUE(s.closed && s.manifold) << tolerance;
  }
}

// The default chord tolerance is half the partition's RMS distance to its
// proxies, floored at 1e-6 of the diagonal. A bump of 5e-6 on a flat square
// (one proxy, whose RMS distance is far below the bump) must get interior
// anchors; with the floor at 1e-5, as it was, the output skipped the bump.
TEST(Approximate, DefaultChordToleranceFollowsANearlyExactPartition) {
  TriangleMesh square = flat_grid(10);
  const double diagonal = std::sqrt(2.0);
  square.positions[5 * 11 + 5][2] = 5e-6 * diagonal;  // the middle vertex
  ApproximateOptions o;
  o.partition.proxies = 1;
  NullProgress progress;
  Approximation a = approximate(square, o, progress);
  ASSERT_TRUE(a.meshing);
  EXPECT_LT(a.meshing->tolerance, 5e-6);
  EXPECT_GT(a.meshing->interior_anchors, 0u);
  const double hausdorff = surface_distance(triangulate(a.meshing->mesh), square, progress).hausdorff() / diagonal;
  EXPECT_LT(hausdorff, 3e-6);
}

// A twisted band has every vertex on its boundary: no region has interior
// vertices, and its boundary arcs can be close to their chords while the band
// between them twists away from the output triangles. The faces themselves
// must be measured, and their corners become anchors.
TEST(Approximate, RegionsWithoutInteriorVerticesStillMeetTheTolerance) {
  auto band = [](int cells, double half_width, double turns) {
    TriangleMesh t;
    for (int i = 0; i <= cells; ++i) {
      double x = double(i) / cells, angle = 2 * std::numbers::pi * turns * x;
      t.positions.push_back({x, -half_width * std::cos(angle), -half_width * std::sin(angle)});
      t.positions.push_back({x, half_width * std::cos(angle), half_width * std::sin(angle)});
    }
    for (int i = 0; i < cells; ++i) {
      Index a = 2 * i, b = a + 1, c = a + 2, d = a + 3;
      t.triangles.push_back({a, c, d});
      t.triangles.push_back({a, d, b});
    }
    return t;
  };
  const double tolerance = 0.002;
  for (int cells : {24, 48})
    for (std::size_t k : {1, 2, 4}) {
      TriangleMesh strip = band(cells, 0.15, 0.25);
      ApproximateOptions o;
      o.partition.proxies = k;
      o.meshing.chord_tolerance = tolerance;
      NullProgress progress;
      Approximation a = approximate(strip, o, progress);
      TriangleMesh out = triangulate(a.meshing->mesh);
      double hausdorff = surface_distance(out, strip, progress, 20'000).hausdorff() / bounding_box_diagonal(strip.positions);
      EXPECT_LT(hausdorff, 3 * tolerance) << cells << " cells, k = " << k;
    }
}

// The faces of each label in one piece (edge-connected): every region is one polygon.
bool regions_are_connected(const PolygonMesh& mesh) {
  TriangleMesh t = triangulate(mesh);
  const TriangleAdjacency adjacency = build_adjacency(t);
  std::map<Index, std::size_t> pieces;
  std::vector<char> seen(t.triangles.size(), 0);
  for (std::size_t f = 0; f < t.triangles.size(); ++f) {
    if (seen[f]) continue;
    ++pieces[t.face_labels[f]];
    std::vector<Index> stack{Index(f)};
    seen[f] = 1;
    while (!stack.empty()) {
      const Index g = stack.back();
      stack.pop_back();
      for (Index h : adjacency.neighbor[g])
        if (h >= 0 && !seen[h] && t.face_labels[h] == t.face_labels[g]) seen[h] = 1, stack.push_back(h);
    }
  }
  for (auto [label, count] : pieces)
    if (count != 1) return false;
  return true;
}

// A unit sphere without its cap above z = 0.5 (the faces whose centroid is
// above it): an open surface with one border loop.
TriangleMesh without_cap(const TriangleMesh& sphere) {
  TriangleMesh open;
  std::vector<Index> index(sphere.positions.size(), -1);
  for (const auto& t : sphere.triangles) {
    if (sphere.positions[t[0]][2] + sphere.positions[t[1]][2] + sphere.positions[t[2]][2] > 1.5) continue;
    std::array<Index, 3> kept{};
    for (int i = 0; i < 3; ++i) {
      if (index[t[i]] < 0) index[t[i]] = Index(open.positions.size()), open.positions.push_back(sphere.positions[t[i]]);
      kept[i] = index[t[i]];
    }
    open.triangles.push_back(kept);
  }
  return open;
}

// The economy stage drops vertices the chord tolerance does not need: the
// same partition and meshing less those vertices, as close to the input as
// the tolerance, with every region corner kept and every region one piece.
TEST(Approximate, EconomyRemovesVerticesTheToleranceDoesNotNeed) {
  TriangleMesh sphere = triangulate(fixtures::uv_sphere(40, 80));
  const double tolerance = 0.005, diagonal = bounding_box_diagonal(sphere.positions);
  for (bool polygons : {false, true}) {
    ApproximateOptions o;
    o.partition.proxies = 30;
    o.meshing.chord_tolerance = tolerance;
    o.meshing.polygons = polygons;
    NullProgress progress;
    const Approximation plain = approximate(sphere, o, progress);
    o.meshing.economy = true;
    const Approximation lean = approximate(sphere, o, progress);
    ASSERT_EQ(plain.partition.face_label, lean.partition.face_label);
    EXPECT_EQ(plain.meshing->vertices_removed, 0u);
    ASSERT_GT(lean.meshing->vertices_removed, 0u) << polygons;
    EXPECT_EQ(lean.meshing->mesh.vertex_count() + lean.meshing->vertices_removed, plain.meshing->mesh.vertex_count());
    EXPECT_EQ(lean.meshing->anchor_vertex.size(), lean.meshing->mesh.vertex_count());

    if (!polygons) {  // (merged polygons are not planar: how they are split back into triangles moves the distance)
      const double plain_distance = surface_distance(triangulate(plain.meshing->mesh), sphere, progress, 20'000).hausdorff() / diagonal;
      const double lean_distance = surface_distance(triangulate(lean.meshing->mesh), sphere, progress, 20'000).hausdorff() / diagonal;
      EXPECT_LT(lean_distance, 1.1 * std::max(tolerance, plain_distance));
    }

    // Collapses keep the remaining vertices where they were, and every region.
    std::map<Index, Point3> plain_position;
    for (std::size_t i = 0; i < plain.meshing->anchor_vertex.size(); ++i)
      plain_position[plain.meshing->anchor_vertex[i]] = plain.meshing->mesh.positions[i];
    for (std::size_t i = 0; i < lean.meshing->anchor_vertex.size(); ++i) {
      auto it = plain_position.find(lean.meshing->anchor_vertex[i]);
      ASSERT_NE(it, plain_position.end());
      EXPECT_EQ(it->second, lean.meshing->mesh.positions[i]);
    }
    EXPECT_EQ(std::set<Index>(lean.meshing->mesh.face_labels.begin(), lean.meshing->mesh.face_labels.end()),
              std::set<Index>(plain.meshing->mesh.face_labels.begin(), plain.meshing->mesh.face_labels.end()));

    // Corners (three regions or more) stay.
    std::map<Index, std::set<Index>> regions_at;  // input vertex -> labels around it in the plain output
    const PolygonMesh& m = plain.meshing->mesh;
    for (std::size_t f = 0; f < m.face_count(); ++f)
      for (std::size_t i = 0; i < m.degree(f); ++i) regions_at[plain.meshing->anchor_vertex[m.face(f)[i]]].insert(m.face_labels[f]);
    const std::set<Index> kept(lean.meshing->anchor_vertex.begin(), lean.meshing->anchor_vertex.end());
    for (const auto& [vertex, labels] : regions_at)
      if (labels.size() >= 3) {
        EXPECT_TRUE(kept.count(vertex)) << "corner " << vertex << " removed";
      }

    SurfaceStatistics s = surface_statistics(lean.meshing->mesh, {}, progress);
    EXPECT_TRUE(s.closed && s.manifold) << polygons;
    EXPECT_EQ(*s.self_intersections, 0u) << polygons;
    EXPECT_TRUE(validate(lean.meshing->mesh).ok()) << polygons;
    EXPECT_TRUE(regions_are_connected(lean.meshing->mesh)) << polygons;
  }
  // An open surface keeps its border: its vertices are never collapsed.
  {
    const TriangleMesh tube = without_cap(sphere);
    ApproximateOptions o;
    o.partition.proxies = 30;
    o.meshing.chord_tolerance = tolerance;
    NullProgress progress;
    const Approximation plain = approximate(tube, o, progress);
    o.meshing.economy = true;
    const Approximation lean = approximate(tube, o, progress);
    EXPECT_GT(lean.meshing->vertices_removed, 0u);
    auto border_vertices = [](const Approximation& a) {
      std::map<std::pair<Index, Index>, int> uses;
      const PolygonMesh& m = a.meshing->mesh;
      for (std::size_t f = 0; f < m.face_count(); ++f)
        for (std::size_t i = 0; i < 3; ++i) ++uses[std::minmax(m.face(f)[i], m.face(f)[(i + 1) % 3])];
      std::set<Index> border;
      for (const auto& [edge, count] : uses)
        if (count == 1) border.insert(a.meshing->anchor_vertex[edge.first]), border.insert(a.meshing->anchor_vertex[edge.second]);
      return border;
    };
    EXPECT_FALSE(border_vertices(plain).empty());
    EXPECT_EQ(border_vertices(lean), border_vertices(plain));
    SurfaceStatistics s = surface_statistics(lean.meshing->mesh, {}, progress);
    EXPECT_TRUE(s.manifold);
    EXPECT_TRUE(validate(lean.meshing->mesh).ok());
  }
  // A converged cube has corners only: nothing to remove.
  ApproximateOptions o;
  o.partition.proxies = 6;
  o.meshing.economy = true;
  NullProgress progress;
  const Approximation cube = approximate(cube_3x3(), o, progress);
  EXPECT_EQ(cube.meshing->mesh.vertex_count(), 8u);
  EXPECT_EQ(cube.meshing->mesh.face_count(), 12u);
  // A tolerance near the schema's lower limit (above 0): on a sphere no vertex
  // can go. (The per-face sample count converted an out-of-range double to
  // int before clamping it, which is undefined behaviour.)
  o.partition.proxies = 12;
  o.meshing.chord_tolerance = 1e-300;
  const Approximation exact = approximate(triangulate(fixtures::uv_sphere(8, 16)), o, progress);
  EXPECT_EQ(exact.meshing->vertices_removed, 0u);
  EXPECT_TRUE(validate(exact.meshing->mesh).ok());
}

// Vertex fitting moves the vertices off a curved input so that it lies on
// both sides of the output: a sphere's chords, all inside it, end nearer,
// with the same faces, regions and topology, closed or open, on any thread
// count. Polygon output is refused: its faces would bend.
TEST(Approximate, VertexFittingBringsTheOutputNearerACurvedInput) {
  TriangleMesh sphere = triangulate(fixtures::uv_sphere(40, 80));
  const double diagonal = bounding_box_diagonal(sphere.positions);
  NullProgress progress;
  for (bool economy : {false, true}) {
    ApproximateOptions o;
    o.partition.proxies = 30;
    o.meshing.economy = economy;
    const Approximation plain = approximate(sphere, o, progress);
    o.meshing.fit_vertices = true;
    const Approximation fitted = approximate(sphere, o, progress);
    ASSERT_EQ(plain.partition.face_label, fitted.partition.face_label);
    const PolygonMesh &before = plain.meshing->mesh, &after = fitted.meshing->mesh;
    ASSERT_EQ(before.face_vertices, after.face_vertices) << economy;
    EXPECT_EQ(before.face_labels, after.face_labels);
    EXPECT_EQ(plain.meshing->fitting.quadric_rounds + plain.meshing->fitting.normal_rounds, 0);
    EXPECT_GE(fitted.meshing->fitting.quadric_rounds + fitted.meshing->fitting.normal_rounds, 1) << economy;
    EXPECT_LT(fitted.meshing->fitting.distance_after, fitted.meshing->fitting.distance_before);

    // The plain output's vertices are on the sphere (its own vertices or
    // points on its proxies' planes near them) and its chords inside; the
    // fitted ones are moved outwards.
    std::size_t outside = 0;
    for (std::size_t v = 0; v < after.positions.size(); ++v)
      outside += norm(after.positions[v]) > norm(before.positions[v]) + 1e-9;
    EXPECT_GT(outside, after.positions.size() / 2) << economy;

    const double plain_distance = surface_distance(triangulate(before), sphere, progress, 50'000).hausdorff() / diagonal;
    const double fitted_distance = surface_distance(triangulate(after), sphere, progress, 50'000).hausdorff() / diagonal;
    EXPECT_LT(fitted_distance, 0.8 * plain_distance) << economy;
    SurfaceStatistics s = surface_statistics(after, {}, progress);
    EXPECT_TRUE(s.closed && s.manifold);
    EXPECT_EQ(*s.self_intersections, 0u);
    EXPECT_TRUE(validate(after).ok());
  }

  // An open surface (the sphere without its cap) keeps its border edges
  // and also gets nearer; the result does not depend on the thread count.
  const TriangleMesh open_sphere = without_cap(sphere);
  ApproximateOptions o;
  o.partition.proxies = 30;
  const Approximation open_plain = approximate(open_sphere, o, progress);
  o.meshing.fit_vertices = true;
  const Approximation open_fitted = approximate(open_sphere, o, progress);
  ASSERT_EQ(open_plain.meshing->mesh.face_vertices, open_fitted.meshing->mesh.face_vertices);
  EXPECT_GE(open_fitted.meshing->fitting.quadric_rounds + open_fitted.meshing->fitting.normal_rounds, 1);
  EXPECT_LT(surface_distance(triangulate(open_fitted.meshing->mesh), open_sphere, progress, 50'000).hausdorff(),
            0.9 * surface_distance(triangulate(open_plain.meshing->mesh), open_sphere, progress, 50'000).hausdorff());
  SurfaceStatistics open_statistics = surface_statistics(open_fitted.meshing->mesh, {}, progress);
  EXPECT_TRUE(open_statistics.manifold);
  EXPECT_FALSE(open_statistics.closed);
  {
    tbb::global_control one_thread(tbb::global_control::max_allowed_parallelism, 1);
    const Approximation serial = approximate(open_sphere, o, progress);
    EXPECT_EQ(serial.meshing->mesh.positions, open_fitted.meshing->mesh.positions);
  }

  o.partition.proxies = 6;
  const TriangleMesh cube = cube_3x3();
  o.meshing.polygons = true;
  try {
    approximate(cube, o, progress);
    ADD_FAILURE() << "fit_vertices with polygons was accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "fit_vertices_with_polygons");
    EXPECT_EQ(e.where().field, "params.fit_vertices");
  }
}

// Above the parallel threshold the regions are flooded and checked in
// parallel: the result must still be valid and identical from run to run.
TEST(Approximate, ParallelMeshingIsValidAndReproducible) {
  TriangleMesh sphere = triangulate(fixtures::uv_sphere(100, 200));
  ASSERT_GE(sphere.triangles.size(), kParallelFaces);
  Approximation first = run(sphere, 30), second = run(sphere, 30);
  const PolygonMesh &a = first.meshing->mesh, &b = second.meshing->mesh;
  EXPECT_EQ(a.positions, b.positions);
  EXPECT_EQ(a.face_vertices, b.face_vertices);
  EXPECT_EQ(first.partition.face_label, second.partition.face_label);
  NullProgress progress;
  SurfaceStatistics s = surface_statistics(a, {.self_intersections = false}, progress);
  EXPECT_TRUE(s.closed && s.manifold);
  EXPECT_TRUE(validate(a).ok());
  EXPECT_GT(first.meshing->tolerance, 0.0);
  EXPECT_LE(first.meshing->tolerance, 0.01);
}

}  // namespace
}  // namespace varimesh::approximate
