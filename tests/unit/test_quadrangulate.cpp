#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <numbers>
#include <optional>
#include <random>
#include <set>

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>

#include "common/error.h"
#include "fixtures/shapes.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/io.h"
#include "mesh/statistics.h"
#include "mesh/vector_math.h"
#include "quadrangulate/crease_snap.h"
#include "quadrangulate/quadrangulate.h"
#include "quadrangulate/pinned_solver.h"
#include "quadrangulate/repair.h"
#include "quadrangulate/untangle.h"

using namespace varimesh;
namespace vq = varimesh::quadrangulate;

namespace {

constexpr int kMajor = 24, kMinor = 12;

TriangleMesh torus() { return triangulate(fixtures::torus(kMajor, kMinor)); }

// The torus fixture's vertex (i, j): i around the axis, j around the tube.
Index torus_vertex(int i, int j) { return Index((i % kMajor) * kMinor + j % kMinor); }

// The two generators of the torus through vertex 0, as loop meta-edges.
vq::SingularityGraphSpec torus_generators(int around_axis, int around_tube) {
  vq::SingularityGraphSpec g;
  g.meta_vertices = {torus_vertex(0, 0)};
  vq::MetaEdgeSpec a, b;
  a.from = a.to = b.from = b.to = 0;
  for (int i = 0; i <= kMajor; ++i) a.path.push_back(torus_vertex(i, 0));
  for (int j = 0; j <= kMinor; ++j) b.path.push_back(torus_vertex(0, j));
  a.isolines = around_axis;
  b.isolines = around_tube;
  g.meta_edges = {a, b};
  return g;
}

// A [0, 3]^3 cube of 3 x 3 squares a side, its 8 corners joined along its 12 edges.
TriangleMesh cube() {
  std::vector<std::array<int, 3>> cells;
  for (int x = 0; x < 3; ++x)
    for (int y = 0; y < 3; ++y)
      for (int z = 0; z < 3; ++z) cells.push_back({x, y, z});
  return triangulate(fixtures::voxel_surface(cells));
}

Index vertex_at(const TriangleMesh& mesh, double x, double y, double z) {
  for (std::size_t v = 0; v < mesh.positions.size(); ++v)
    if (mesh.positions[v] == Point3{x, y, z}) return Index(v);
  return -1;
}

vq::SingularityGraphSpec cube_edges(const TriangleMesh& mesh) {
  vq::SingularityGraphSpec g;
  for (int c = 0; c < 8; ++c) g.meta_vertices.push_back(vertex_at(mesh, 3.0 * (c & 1), 3.0 * (c >> 1 & 1), 3.0 * (c >> 2)));
  for (int a = 0; a < 8; ++a)
    for (int bit = 0; bit < 3; ++bit)
      if (!(a & (1 << bit))) {
        vq::MetaEdgeSpec e;
        e.from = a;
        e.to = a | (1 << bit);
        g.meta_edges.push_back(e);  // the shortest path: straight along the cube's edge
      }
  return g;
}

constexpr int kSegments = 24, kRings = 6;
TriangleMesh cylinder() { return triangulate(fixtures::open_cylinder(kSegments, kRings)); }
Index cylinder_vertex(int ring, int j) { return Index(ring * kSegments + j % kSegments); }

// The two boundary loops and a seam between them.
vq::SingularityGraphSpec cylinder_graph() {
  vq::SingularityGraphSpec g;
  g.meta_vertices = {cylinder_vertex(0, 0), cylinder_vertex(kRings, 0)};
  vq::MetaEdgeSpec bottom, top, seam;
  bottom.from = bottom.to = 0;
  top.from = top.to = 1;
  for (int j = 0; j <= kSegments; ++j) {
    bottom.path.push_back(cylinder_vertex(0, j));
    top.path.push_back(cylinder_vertex(kRings, j));
  }
  seam.from = 0;
  seam.to = 1;
  g.meta_edges = {bottom, top, seam};
  return g;
}

vq::Quadrangulation run(const TriangleMesh& mesh, const vq::SingularityGraphSpec& graph) {
  vq::QuadrangulateOptions options;
  options.graph = graph;
  NullProgress progress;
  return vq::quadrangulate(mesh, options, progress);
}

std::string error_of(const TriangleMesh& mesh, const vq::SingularityGraphSpec& graph) {
  try {
    run(mesh, graph);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Quadrangulate, TorusWithItsGeneratorsCutIsFullyRegular) {
  vq::Quadrangulation q = run(torus(), torus_generators(16, 6));
  EXPECT_EQ(q.graph.face_cycle.size(), 1u);
  EXPECT_EQ(q.broken_chains, 0u);
  EXPECT_EQ(q.dropped_faces, 0u);
  EXPECT_EQ(q.potentials.flipped_triangles, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u);
  EXPECT_EQ(q.statistics.faces_by_degree.at(4), 16u * 6u);
  EXPECT_TRUE(q.statistics.irregular_by_valence.empty());
  EXPECT_EQ(q.tiling.positions.size(), 16u * 6u);  // a closed genus-1 quad mesh: V = F
  EXPECT_EQ(q.statistics.degenerate_faces, 0u);
  for (vq::Continuity c : q.meta.continuity) EXPECT_EQ(c, vq::Continuity::Regular);
}

// The README's torus (48 x 24 vertices, coordinates rounded to 6 decimals)
// at more quads than triangles along a generator: the solver leaves u on the
// cut 2e-9 off the integer, and the isolines near it must still join up.
TEST(Quadrangulate, FinerTorusTilingThanItsTrianglesStaysFullyRegular) {
  constexpr int major = 48, minor = 24;
  std::ifstream file(VARIMESH_EXAMPLES "/torus.off", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  TriangleMesh mesh = triangulate(read_geometry(bytes).surface);
  ASSERT_EQ(mesh.positions.size(), std::size_t(major * minor));
  vq::SingularityGraphSpec g;
  g.meta_vertices = {0};
  vq::MetaEdgeSpec a, b;
  a.from = a.to = b.from = b.to = 0;
  for (int i = 0; i <= major; ++i) a.path.push_back(Index((i % major) * minor));
  for (int j = 0; j <= minor; ++j) b.path.push_back(Index(j % minor));
  a.isolines = 53;
  b.isolines = 12;
  g.meta_edges = {a, b};
  vq::Quadrangulation q = run(mesh, g);
  EXPECT_EQ(q.broken_chains, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u);
  EXPECT_EQ(q.statistics.faces_by_degree.at(4), 53u * 12u);
  EXPECT_TRUE(q.statistics.irregular_by_valence.empty());
  EXPECT_EQ(q.statistics.degenerate_faces, 0u);
}

namespace {
// The cube's edges as meta-edges, three quads along each.
vq::Quadrangulation cube_tiling(const TriangleMesh& mesh) {
  vq::QuadrangulateOptions options;
  options.graph = cube_edges(mesh);
  options.target_edge_length = 1.0;
  NullProgress progress;
  return vq::quadrangulate(mesh, options, progress);
}
}  // namespace

TEST(Quadrangulate, CubeEdgesGiveThreeQuadsPerEdgeAndValenceThreeCorners) {
  vq::Quadrangulation q = cube_tiling(cube());
  EXPECT_EQ(q.graph.face_cycle.size(), 6u);
  for (int d : q.meta.isolines) EXPECT_EQ(d, 3);
  EXPECT_EQ(q.broken_chains, 0u);
  EXPECT_EQ(q.potentials.flipped_triangles, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u);
  EXPECT_EQ(q.statistics.faces_by_degree.at(4), 54u);
  ASSERT_EQ(q.statistics.irregular_by_valence.size(), 1u);
  EXPECT_EQ(q.statistics.irregular_by_valence.at(3), 8u);
  EXPECT_EQ(q.tiling.positions.size(), 56u);
  EXPECT_LT(q.statistics.angle_deviation_max, 1e-6);  // the cube's own grid
}

TEST(Quadrangulate, CylinderBoundariesBecomeIsolines) {
  vq::SingularityGraphSpec graph = cylinder_graph();
  graph.meta_edges[0].isolines = 12;
  graph.meta_edges[2].isolines = 3;
  vq::Quadrangulation q = run(cylinder(), graph);
  EXPECT_EQ(q.meta.continuity[2], vq::Continuity::Regular);
  EXPECT_EQ(q.meta.continuity[0], vq::Continuity::Boundary);
  EXPECT_EQ(q.meta.isolines[1], 12);  // opposite sides of the rectangle
  EXPECT_EQ(q.broken_chains, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u);
  EXPECT_EQ(q.statistics.faces_by_degree.at(4), 36u);
  EXPECT_TRUE(q.statistics.irregular_by_valence.empty());
  EXPECT_EQ(q.statistics.boundary_irregular, 0u);
  EXPECT_EQ(q.tiling.positions.size(), 48u);
  for (const Point3& p : q.tiling.positions) {  // on the cylinder, and on the boundary rings where z is 0 or 1
    EXPECT_NEAR(std::hypot(p[0], p[1]), 1.0, 0.02);
    EXPECT_NEAR(p[2] * 3, std::round(p[2] * 3), 1e-9);
  }
}

TEST(Quadrangulate, BadGraphsAreRejectedWithTheirReason) {
  TriangleMesh t = torus();
  vq::SingularityGraphSpec one_generator = torus_generators(16, 6);
  one_generator.meta_edges.pop_back();
  EXPECT_NE(error_of(t, one_generator).find("not a disk"), std::string::npos) << error_of(t, one_generator);

  vq::SingularityGraphSpec out_of_range = torus_generators(16, 6);
  out_of_range.meta_vertices[0] = 100000;
  EXPECT_NE(error_of(t, out_of_range).find("out of range"), std::string::npos);

  vq::SingularityGraphSpec crossing = torus_generators(16, 6);
  crossing.meta_vertices.push_back(torus_vertex(3, 3));
  crossing.meta_vertices.push_back(torus_vertex(3, 9));
  vq::MetaEdgeSpec across;  // from (3, 3) down through (3, 0), on the loop around the axis, to (3, 9)
  across.from = 1;
  across.to = 2;
  for (int j = 3; j >= -3; --j) across.path.push_back(torus_vertex(3, (j + kMinor) % kMinor));
  crossing.meta_edges.push_back(across);
  EXPECT_NE(error_of(t, crossing).find("cross at mesh vertex " + std::to_string(torus_vertex(3, 0))), std::string::npos)
      << error_of(t, crossing);

  vq::SingularityGraphSpec jump = torus_generators(16, 6);
  jump.meta_edges[1].path[3] = torus_vertex(5, 5);
  EXPECT_NE(error_of(t, jump).find("share no mesh edge"), std::string::npos) << error_of(t, jump);

  vq::SingularityGraphSpec tagged = torus_generators(16, 6);
  tagged.meta_edges[0].tag_forward = vq::kPlusU;
  EXPECT_NE(error_of(t, tagged).find("tag all or none"), std::string::npos);

  vq::SingularityGraphSpec skew = torus_generators(16, 6);
  skew.meta_edges[0].tag_forward = skew.meta_edges[0].tag_backward = vq::kPlusU;
  skew.meta_edges[1].tag_forward = skew.meta_edges[1].tag_backward = vq::kPlusV;
  EXPECT_NE(error_of(t, skew).find("not an orthogonal polygon"), std::string::npos) << error_of(t, skew);

  TriangleMesh c = cylinder();
  vq::SingularityGraphSpec seam_only = cylinder_graph();
  seam_only.meta_edges.erase(seam_only.meta_edges.begin(), seam_only.meta_edges.begin() + 2);
  EXPECT_NE(error_of(c, seam_only).find("lies on no meta-edge"), std::string::npos);

  // Absurd counts are refused before anything is contoured.
  vq::SingularityGraphSpec huge = torus_generators(100000, 100000);
  try {
    run(t, huge);
    ADD_FAILURE() << "10^10 quads were not refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "too_many_quads") << e.what();
  }
  // So is an edge length that makes the counts overflow an integer (they
  // were rounded with lround, undefined past 2^63, and came out as 1).
  vq::QuadrangulateOptions vanishing;
  vanishing.graph = torus_generators(16, 6);
  vanishing.graph.meta_edges[0].isolines = vanishing.graph.meta_edges[1].isolines = std::nullopt;
  vanishing.target_edge_length = 1e-300;
  try {
    NullProgress progress;
    vq::plan_tiling(t, vanishing, progress);
    ADD_FAILURE() << "an edge length of 1e-300 was not refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "too_many_quads") << e.what();
    EXPECT_EQ(e.where().field, "params.target_edge_length");
  }

  vq::SingularityGraphSpec conflict = cylinder_graph();
  conflict.meta_edges[0].isolines = 12;
  conflict.meta_edges[1].isolines = 10;
  EXPECT_NE(error_of(c, conflict).find("conflict"), std::string::npos) << error_of(c, conflict);
}

TEST(Quadrangulate, TwoPolesJoinedByARegularLineGiveALatitudeLongitudeTiling) {
  PolygonMesh sphere = fixtures::uv_sphere(24, 32);
  TriangleMesh mesh = triangulate(sphere);
  vq::SingularityGraphSpec graph;
  graph.meta_vertices = {0, Index(mesh.positions.size() - 1)};  // the poles
  vq::MetaEdgeSpec meridian;
  meridian.from = 0;
  meridian.to = 1;
  meridian.isolines = 8;
  graph.meta_edges = {meridian};
  graph.pole_isolines = {{0, 16}};
  vq::Quadrangulation q = run(mesh, graph);
  EXPECT_EQ(q.meta.continuity[0], vq::Continuity::Regular);
  EXPECT_EQ(q.broken_chains, 0u);
  EXPECT_EQ(q.dropped_faces, 0u);
  // 8 bands of 16: quads, and a fan of 16 triangles at each pole.
  EXPECT_EQ(q.statistics.faces_by_degree[4], 16u * 6u);
  EXPECT_EQ(q.statistics.faces_by_degree[3], 32u);
  EXPECT_EQ(q.statistics.faces_by_degree.size(), 2u);
  EXPECT_EQ(q.tiling.positions.size(), 16u * 7u + 2u);
  ASSERT_EQ(q.statistics.irregular_by_valence.size(), 1u);
  EXPECT_EQ(q.statistics.irregular_by_valence.at(16), 2u);
  // Latitudes are circles: every vertex of a ring at the same height.
  std::map<long, std::vector<double>> heights;
  for (const Point3& p : q.tiling.positions) heights[std::lround(std::atan2(std::hypot(p[0], p[1]), p[2]) * 8 / M_PI)].push_back(p[2]);
  for (const auto& [ring, zs] : heights)
    for (double z : zs) EXPECT_NEAR(z, zs.front(), 0.02) << "ring " << ring;
}

// Two "square" singularities on a sphere (section 2.4.2.4, figure 2.33): a
// square of meta-edges around each pole and a line joining them. Each square
// meets the band between them with regular, switch, reverse and switch
// continuity in turn; its corners are the four quarter-poles: the tiling is
// that of a cube.
TEST(Quadrangulate, SquareSingularitiesGiveFourValenceThreeCornersEach) {
  constexpr int rings = 24, segments = 32;
  TriangleMesh mesh = triangulate(fixtures::uv_sphere(rings, segments));
  auto at = [&](int ring, int j) { return Index(1 + (ring - 1) * segments + j % segments); };
  vq::SingularityGraphSpec graph;
  for (int ring : {6, 18})
    for (int j = 0; j < segments; j += segments / 4) graph.meta_vertices.push_back(at(ring, j));
  for (int square = 0; square < 2; ++square)
    for (int side = 0; side < 4; ++side) {
      vq::MetaEdgeSpec e;
      e.from = 4 * square + side;
      e.to = 4 * square + (side + 1) % 4;
      for (int j = side * segments / 4; j <= (side + 1) * segments / 4; ++j) e.path.push_back(at(square == 0 ? 6 : 18, j));
      e.isolines = 4;
      graph.meta_edges.push_back(e);
    }
  vq::MetaEdgeSpec line;
  line.from = 0;
  line.to = 4;
  line.isolines = 6;
  for (int ring = 6; ring <= 18; ++ring) line.path.push_back(at(ring, 0));
  graph.meta_edges.push_back(line);

  vq::Quadrangulation q = run(mesh, graph);
  ASSERT_EQ(q.graph.face_cycle.size(), 3u);
  std::map<vq::Continuity, int> around_square;
  for (int e = 0; e < 4; ++e) ++around_square[q.meta.continuity[e]];
  EXPECT_EQ(around_square[vq::Continuity::Regular], 1);
  EXPECT_EQ(around_square[vq::Continuity::Reverse], 1);
  EXPECT_EQ(around_square[vq::Continuity::Switch] + around_square[vq::Continuity::ReverseSwitch], 2);
  EXPECT_EQ(q.broken_chains, 0u);
  EXPECT_EQ(q.potentials.flipped_triangles, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u);
  EXPECT_EQ(q.statistics.faces_by_degree.at(4), 16u + 16u + 16u * 6u);
  EXPECT_EQ(q.tiling.positions.size(), 130u);  // a closed genus-0 quad mesh: V = F + 2
  ASSERT_EQ(q.statistics.irregular_by_valence.size(), 1u);
  EXPECT_EQ(q.statistics.irregular_by_valence.at(3), 8u);
  EXPECT_EQ(q.statistics.degenerate_faces, 0u);
}

// At every vertex inside a meta-edge, the two sides' (u, v) differ by that
// meta-edge's chart change (equation 2.3 and its reverse and switch forms),
// and the modified Laplace equation holds: sum over the vertex's edges of
// w_ij R^T (X_i - X_j) = 0, each difference taken in its triangle's chart and
// turned back into the vertex's own chart.
TEST(Quadrangulate, ContinuityEquationsHoldAtEverySingularVertex) {
  TriangleMesh mesh = cube();
  vq::Quadrangulation q = cube_tiling(mesh);
  const auto& g = q.graph;
  std::vector<bool> meta(mesh.positions.size(), false);
  for (Index v : g.meta_vertex) meta[v] = true;
  std::map<Index, std::map<Index, vq::UV>> value_by_wedge;  // vertex -> wedge -> (u, v)
  std::map<Index, Eigen::Vector2d> residual;
  std::set<int> kinds;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      Index v = mesh.triangles[t][k];
      if (meta[v]) continue;
      Index w = g.corner_wedge[t][k];
      value_by_wedge[v][w] = q.potentials.corner_uv[t][k];
      // This corner's chart is the vertex's own (forward side, or inside a
      // meta-face) or the backward side's, a chart change away.
      Index h = g.wedge_half_edge[w];
      int rotation = h >= 0 && !g.half_edges[h].forward ? q.meta.rotation[g.half_edges[h].edge] : 0;
      for (int side : {1, 2}) {
        int j = (k + side) % 3, opposite = (k + 3 - side) % 3;
        const Point3& o = mesh.positions[mesh.triangles[t][opposite]];
        Vector3 a = sub(mesh.positions[v], o), b = sub(mesh.positions[mesh.triangles[t][j]], o);
        double weight = 0.5 * dot(a, b) / norm(cross(a, b));
        vq::UV d = {q.potentials.corner_uv[t][k][0] - q.potentials.corner_uv[t][j][0],
                    q.potentials.corner_uv[t][k][1] - q.potentials.corner_uv[t][j][1]};
        vq::UV back = vq::rotate(d, -rotation);
        residual.try_emplace(v, Eigen::Vector2d::Zero()).first->second += weight * Eigen::Vector2d(back[0], back[1]);
      }
    }
  std::size_t on_lines = 0;
  for (const auto& [v, wedges] : value_by_wedge) {
    EXPECT_LT(residual[v].norm(), 1e-8) << "vertex " << v;
    if (wedges.size() != 2) continue;
    ++on_lines;
    auto forward = wedges.begin(), backward = std::next(forward);
    if (!g.half_edges[g.wedge_half_edge[forward->first]].forward) std::swap(forward, backward);
    Index e = g.half_edges[g.wedge_half_edge[forward->first]].edge;
    kinds.insert(int(q.meta.continuity[e]));
    vq::UV mapped = vq::rotate(forward->second, q.meta.rotation[e]);
    EXPECT_NEAR(mapped[0] + q.meta.translation[e][0], backward->second[0], 1e-12) << "vertex " << v;
    EXPECT_NEAR(mapped[1] + q.meta.translation[e][1], backward->second[1], 1e-12) << "vertex " << v;
  }
  EXPECT_EQ(on_lines, 12u * 2u);  // two vertices inside each cube edge
  EXPECT_GE(kinds.size(), 2u);    // the cube's edges mix continuity types
}

TEST(Quadrangulate, ADegreeTwoVertexIsRemovedByMergingItsTwoFaces) {
  // Two quads around vertex 0, which only they touch: (0, 1, 2, 3) and (0, 3, 4, 1).
  PolygonMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {-1, -1, 0}};
  const Index a[] = {0, 1, 2, 3}, b[] = {0, 3, 4, 1};
  m.add_face(a, 4);
  m.add_face(b, 4);
  EXPECT_EQ(vq::remove_degree_two_vertices(m), 1u);
  ASSERT_EQ(m.face_count(), 1u);
  EXPECT_EQ(m.degree(0), 4u);
  EXPECT_EQ(m.positions.size(), 4u);
  for (const Point3& p : m.positions) EXPECT_NE(p, (Point3{0, 0, 0}));
  // A quad mesh without such vertices is left alone.
  PolygonMesh grid = fixtures::unit_cube_quads();
  EXPECT_EQ(vq::remove_degree_two_vertices(grid), 0u);
  EXPECT_EQ(grid.face_count(), 6u);
}

// Automatic mode on a cube: the cross field follows the creases, its only
// singularities are the eight corners (valence 3), and the tiling follows the
// creases: the 12 cube edges are covered by tiling edges.
TEST(Quadrangulate, CubeInAutomaticModeIsTiledAlongItsCreases) {
  TriangleMesh mesh = cube();
  vq::QuadrangulateOptions options;
  options.mode = vq::QuadrangulateOptions::Mode::Automatic;
  options.target_edge_length = 0.5;
  NullProgress progress;
  vq::Quadrangulation q = vq::quadrangulate(mesh, options, progress);
  EXPECT_EQ(q.singularities, 8u);
  EXPECT_EQ(q.feature_edges, 12u * 3u);  // three triangle edges along each cube edge
  EXPECT_EQ(q.potentials.flipped_triangles, 0u);
  EXPECT_EQ(q.broken_chains, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u) << q.statistics.faces_by_degree.rbegin()->first;
  EXPECT_GT(q.statistics.faces_by_degree.at(4), 0u);
  ASSERT_EQ(q.statistics.irregular_by_valence.size(), 1u);
  EXPECT_EQ(q.statistics.irregular_by_valence.at(3), 8u);  // the cube's corners
  EXPECT_EQ(q.statistics.degenerate_faces, 0u);
  // Along every crease, tiling edges: both ends on the same cube edge.
  auto on_crease = [](const Point3& p) {
    int extreme = 0;
    for (double x : p) extreme += std::abs(x) < 1e-9 || std::abs(x - 3) < 1e-9;
    return extreme >= 2;
  };
  double crease_length = 0;
  for (std::size_t f = 0; f < q.tiling.face_count(); ++f)
    for (std::size_t i = 0; i < 4; ++i) {
      const Point3& a = q.tiling.positions[q.tiling.face(f)[i]];
      const Point3& b = q.tiling.positions[q.tiling.face(f)[(i + 1) % 4]];
      int shared = 0;
      for (int k = 0; k < 3; ++k) shared += (std::abs(a[k]) < 1e-9 || std::abs(a[k] - 3) < 1e-9) && a[k] == b[k];
      if (on_crease(a) && on_crease(b) && shared >= 2) crease_length += norm(sub(a, b));
    }
  EXPECT_NEAR(crease_length / 2, 12 * 3.0, 1e-6);  // each crease edge is seen from its two faces
}

// A trisector (section 2.4.2.4, figure 2.32): three reverse lines from the
// centre of a flat hexagon to every other corner. Each of the three
// meta-faces is a rectangle in the (u, v) plane whose side passes straight
// through the centre, so the centre is a vertex of valence 6 and the tiling
// stays all quads.
TEST(Quadrangulate, ATrisectorGivesAValenceSixVertexInAPureQuadTiling) {
  constexpr int n = 12;  // lattice rings of the hexagon
  TriangleMesh mesh;
  std::map<std::pair<int, int>, Index> at;
  auto inside = [&](int i, int j) { return std::max({std::abs(i), std::abs(j), std::abs(i + j)}) <= n; };
  for (int i = -n; i <= n; ++i)
    for (int j = -n; j <= n; ++j)
      if (inside(i, j)) {
        at[{i, j}] = Index(mesh.positions.size());
        mesh.positions.push_back({i + 0.5 * j, j * std::sqrt(3.0) / 2, 0});
      }
  for (int i = -n; i < n; ++i)
    for (int j = -n; j < n; ++j) {
      if (inside(i, j) && inside(i + 1, j) && inside(i, j + 1)) mesh.triangles.push_back({at[{i, j}], at[{i + 1, j}], at[{i, j + 1}]});
      if (inside(i + 1, j) && inside(i + 1, j + 1) && inside(i, j + 1))
        mesh.triangles.push_back({at[{i + 1, j}], at[{i + 1, j + 1}], at[{i, j + 1}]});
    }
  // Corners counter-clockwise from angle 0, as (i, j) steps.
  const std::array<std::pair<int, int>, 6> corner = {{{n, 0}, {0, n}, {-n, n}, {-n, 0}, {0, -n}, {n, -n}}};
  auto straight = [&](std::pair<int, int> a, std::pair<int, int> b, int from, int to) {
    std::vector<Index> path;
    for (int k = from; k <= to; ++k)
      path.push_back(at[{a.first + (b.first - a.first) * k / n, a.second + (b.second - a.second) * k / n}]);
    return path;
  };
  vq::SingularityGraphSpec g;
  g.meta_vertices.push_back(at[{0, 0}]);                              // 0: the centre
  for (const auto& c : corner) g.meta_vertices.push_back(at[c]);      // 1..6: H0..H5
  auto add_edge = [&](Index from, Index to, std::vector<Index> path, int forward, int backward, std::optional<int> isolines) {
    vq::MetaEdgeSpec e;
    e.from = from;
    e.to = to;
    e.path = std::move(path);
    e.tag_forward = forward;
    e.tag_backward = backward;
    e.isolines = isolines;
    g.meta_edges.push_back(std::move(e));
  };
  for (int s = 0; s < 3; ++s) {
    const int h0 = 2 * s, h1 = 2 * s + 1, h2 = (2 * s + 2) % 6;
    // The line from the centre to H_{2s}: +u on both sides (reverse).
    add_edge(0, 1 + h0, straight({0, 0}, corner[h0], 0, n), vq::kPlusU, vq::kPlusU, 2);
    // The face's boundary: H0 -> H1 (+v), H1 -> M (-u), M -> H2 (-v), M halfway along H1 H2.
    add_edge(1 + h0, 1 + h1, straight(corner[h0], corner[h1], 0, n), vq::kPlusV, vq::kPlusV, 3);
    Index middle = Index(g.meta_vertices.size());
    g.meta_vertices.push_back(straight(corner[h1], corner[h2], n / 2, n / 2)[0]);
    add_edge(1 + h1, middle, straight(corner[h1], corner[h2], 0, n / 2), vq::kMinusU, vq::kMinusU, std::nullopt);
    add_edge(middle, 1 + h2, straight(corner[h1], corner[h2], n / 2, n), vq::kMinusV, vq::kMinusV, std::nullopt);
  }
  vq::Quadrangulation q = run(mesh, g);
  for (int s = 0; s < 3; ++s) EXPECT_EQ(q.meta.continuity[4 * s], vq::Continuity::Reverse);
  EXPECT_EQ(q.meta.isolines[2], 4);  // the side opposite the centre: both lines
  EXPECT_EQ(q.broken_chains, 0u);
  EXPECT_EQ(q.potentials.flipped_triangles, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u);
  EXPECT_EQ(q.statistics.faces_by_degree.at(4), 3u * 4u * 3u);
  ASSERT_EQ(q.statistics.irregular_by_valence.size(), 1u);
  EXPECT_EQ(q.statistics.irregular_by_valence.at(6), 1u);
  EXPECT_EQ(q.statistics.boundary_irregular, 0u);
  // The quads at the three points M have a straight (180 degree) corner by
  // this design, which the statistics count as degenerate; no other face is.
  EXPECT_LE(q.statistics.degenerate_faces, 3u);
  for (std::size_t f = 0; f < q.tiling.face_count(); ++f) {
    const Index* v = q.tiling.face(f);
    Vector3 area{0, 0, 0};
    for (int k = 0; k < 4; ++k) area = add(area, cross(q.tiling.positions[v[k]], q.tiling.positions[v[(k + 1) % 4]]));
    EXPECT_GT(area[2], 0.1) << "face " << f;  // counter-clockwise, like the input
  }
}

namespace {

vq::Quadrangulation automatic(const TriangleMesh& mesh, std::size_t quads, int surface_fit_sweeps = 4) {
  vq::QuadrangulateOptions options;
  options.mode = vq::QuadrangulateOptions::Mode::Automatic;
  options.target_quads = quads;
  options.surface_fit_sweeps = surface_fit_sweeps;
  NullProgress progress;
  return vq::quadrangulate(mesh, options, progress);
}

// Euler characteristic of a polygon mesh: V - E + F.
long euler_characteristic(const PolygonMesh& m) {
  NullProgress progress;
  return surface_statistics(m, {.self_intersections = false}, progress).euler_characteristic;
}

}  // namespace

// Automatic mode on a torus: the field follows the two principal directions,
// which have no singularity, so the tiling is a regular grid of about the
// quads asked for, still a torus.
TEST(Quadrangulate, TorusInAutomaticModeIsAFullyRegularGrid) {
  vq::Quadrangulation q = automatic(triangulate(fixtures::torus(48, 24)), 400);
  EXPECT_EQ(q.singularities, 0u);
  EXPECT_EQ(q.potentials.flipped_triangles, 0u);
  EXPECT_EQ(q.broken_chains, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u);
  const std::size_t quads = q.statistics.faces_by_degree.at(4);
  EXPECT_GT(quads, 300u);
  EXPECT_LT(quads, 500u);
  EXPECT_TRUE(q.statistics.irregular_by_valence.empty());
  EXPECT_EQ(q.statistics.degenerate_faces, 0u);
  EXPECT_EQ(euler_characteristic(q.tiling), 0);
  EXPECT_LT(q.statistics.angle_deviation_mean, 5.0);
}

// A coarse torus is so symmetric that cross-field differences across some
// edges lie exactly half-way between two quarter turns. Rounded separately
// on each side, the two matchings of such an edge disagreed, and the seamless
// stage stopped with "a turning fan at a regular vertex" at every quad count.
TEST(Quadrangulate, CoarseSymmetricTorusInAutomaticModeTilesAsATorus) {
  for (std::size_t target : {100u, 200u}) {
    SCOPED_TRACE(target);
    vq::Quadrangulation q = automatic(triangulate(fixtures::torus(8, 6)), target);
    ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u);
    EXPECT_GT(q.statistics.faces_by_degree.at(4), target / 2);
    EXPECT_EQ(q.statistics.degenerate_faces, 0u);
    EXPECT_EQ(euler_characteristic(q.tiling), 0);
  }
}

// A collapsed parameterization contoured into no tiling, or a broken one,
// and was returned as a success. A 5 x 5 torus has creases (turns of 72
// degrees) at every segment: at the default feature angle they pin the
// integer parameterization to an area of 3 quads for 100 planned. Refused
// now, naming feature_angle, which mends it here; a genus-2 block asked for
// a single quad names target_quads.
TEST(Quadrangulate, ABrokenTilingIsRefusedNamingWhatMendsIt) {
  auto refusal = [](const TriangleMesh& mesh, std::size_t quads, double feature_angle) {
    vq::QuadrangulateOptions options;
    options.mode = vq::QuadrangulateOptions::Mode::Automatic;
    options.target_quads = quads;
    options.feature_angle_degrees = feature_angle;
    NullProgress progress;
    try {
      vq::quadrangulate(mesh, options, progress);
    } catch (const InputError& e) {
      return e.code() + " @ " + e.where().field;
    }
    return std::string("none");
  };
  const TriangleMesh ring = triangulate(fixtures::torus(5, 5));
  EXPECT_EQ(refusal(ring, 100, 40), "tiling_failed @ params.feature_angle");
  EXPECT_EQ(refusal(ring, 100, 80), "none");
  EXPECT_EQ(refusal(triangulate(fixtures::double_torus()), 1, 180), "tiling_failed @ params.target_quads");
}

// A fine input is parameterized on a simplified copy and the tiling put back
// onto the input: a torus of 46K triangles, simplified to 6,000, still tiles as
// a regular grid whose vertices lie on the fine torus.
TEST(Quadrangulate, FineInputsAreParameterizedOnASimplifiedCopy) {
  const TriangleMesh fine = triangulate(fixtures::torus(192, 120));
  vq::QuadrangulateOptions options;
  options.mode = vq::QuadrangulateOptions::Mode::Automatic;
  options.target_quads = 400;
  options.parameterized_triangles = 6000;
  NullProgress progress;
  vq::Quadrangulation q = vq::quadrangulate(fine, options, progress);
  EXPECT_EQ(q.simplified_from, fine.triangles.size());
  EXPECT_LE(q.mesh.triangles.size(), 6100u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u);
  EXPECT_GT(q.statistics.faces_by_degree.at(4), 300u);
  EXPECT_EQ(q.statistics.degenerate_faces, 0u);
  EXPECT_EQ(euler_characteristic(q.tiling), 0);
  // On the input, not on the simplified copy (without the surface fit,
  // which moves them off the input on purpose).
  options.surface_fit_sweeps = 0;
  const vq::Quadrangulation on_input = vq::quadrangulate(fine, options, progress);
  PointDistance d = point_distance(on_input.tiling.positions, fine, progress);
  EXPECT_LT(d.max, 1e-9);
  // Below the threshold nothing is simplified.
  options.parameterized_triangles = fine.triangles.size();
  EXPECT_EQ(vq::quadrangulate(fine, options, progress).simplified_from, 0u);
}

// On a sphere the field needs singularities of total index 2: valence-3 and
// valence-5 vertices of the tiling, one per singular vertex of the field,
// and the tiling is all quads and still a sphere.
TEST(Quadrangulate, SphereInAutomaticModeHasItsSingularitiesAsItsOnlyIrregularVertices) {
  // A 6 x 6 x 6 block of voxels blown up onto the unit sphere.
  std::vector<std::array<int, 3>> cells;
  for (int x = 0; x < 6; ++x)
    for (int y = 0; y < 6; ++y)
      for (int z = 0; z < 6; ++z) cells.push_back({x, y, z});
  TriangleMesh sphere = triangulate(fixtures::voxel_surface(cells));
  for (Point3& p : sphere.positions) p = normalized(sub(p, Point3{3, 3, 3}), {0, 0, 1});
  vq::Quadrangulation q = automatic(sphere, 300);
  EXPECT_GE(q.singularities, 8u);
  EXPECT_EQ(q.potentials.flipped_triangles, 0u);
  EXPECT_EQ(q.broken_chains, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u) << q.statistics.faces_by_degree.rbegin()->first;
  // Next to the corners a quad or two comes out non-convex (an arrow): not
  // yet zero, as the issue asks, but bounded.
  EXPECT_LE(q.statistics.degenerate_faces, q.tiling.face_count() / 50);
  EXPECT_EQ(euler_characteristic(q.tiling), 2);
  std::size_t irregular = 0;
  long index_sum = 0;  // sum over vertices of (4 - valence): 4 x Euler characteristic for a closed quad mesh
  for (const auto& [valence, count] : q.statistics.irregular_by_valence) {
    irregular += count;
    index_sum += (4 - long(valence)) * long(count);
  }
  EXPECT_EQ(irregular, q.singularities);
  EXPECT_EQ(index_sum, 8);
}

// A tip (a cone sharper than a cube's corner) gets integer (u, v): a tiling
// vertex sits exactly on it instead of a quad cutting it off. The Max Planck
// head's spike at vertex 195 (an angle defect of 138 degrees, with a cut
// through it) is one. (Its other spike, vertex 226, is not yet: the
// parameterization collapses it onto its neighbour, a deep saddle.)
TEST(Quadrangulate, TipsOfTheHeadAreTilingVertices) {
  const std::string path = std::string(VARIMESH_SHARED_DATA) + "/meshes/decimated-max.obj";
  std::ifstream file(path);
  if (!file) GTEST_SKIP() << "no shared data at " << path;
  std::string bytes((std::istreambuf_iterator<char>(file)), {});
  TriangleMesh head = triangulate(read_geometry(bytes).surface);
  vq::Quadrangulation q = automatic(head, 2000, 0);  // the surface fit would move it off the input
  EXPECT_GE(q.tips, 2u);
  const double diagonal = bounding_box_diagonal(head.positions);
  double nearest = INFINITY;
  for (const Point3& p : q.tiling.positions) nearest = std::min(nearest, norm(sub(p, head.positions[195])));
  EXPECT_LT(nearest, 1e-9 * diagonal);
  EXPECT_EQ(q.statistics.faces_by_degree.size(), 1u);
}

// A field that asks for more quads than the service allows is refused
// before any work, naming the parameter.
TEST(Quadrangulate, AutomaticModeRefusesAbsurdQuadCountsAndFeatureAngles) {
  vq::QuadrangulateOptions options;
  options.mode = vq::QuadrangulateOptions::Mode::Automatic;
  options.target_quads = 100'000'000;
  NullProgress progress;
  try {
    vq::plan_tiling(triangulate(fixtures::torus(24, 12)), options, progress);
    FAIL() << "accepted 1e8 quads";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "too_many_quads");
  }
  options.target_quads = 100;
  options.feature_angle_degrees = 0;
  EXPECT_THROW(vq::plan_tiling(triangulate(fixtures::torus(24, 12)), options, progress), InputError);
}

// A sheet pleated like an accordion: at its sharp folds the tangent plane of
// an integer point cannot order its isolines (it merged quads into 12-gons and
// cut holes before); the (u, v) charts order them exactly.
TEST(Quadrangulate, AnAccordionSheetTilesWithQuadsOnlyAcrossItsSharpFolds) {
  auto accordion = [](int folds, double depth) {
    const int nx = 12 * folds, ny = 24;
    TriangleMesh m;
    for (int i = 0; i <= nx; ++i)
      for (int j = 0; j <= ny; ++j) {
        double phase = double(i) / nx * folds;
        m.positions.push_back({double(i) / nx, double(j) / ny, depth * 2 * std::abs(phase - std::floor(phase) - 0.5)});
      }
    for (int i = 0; i < nx; ++i)
      for (int j = 0; j < ny; ++j) {
        Index a = i * (ny + 1) + j, b = a + ny + 1;
        m.triangles.push_back({a, b, b + 1});
        m.triangles.push_back({a, b + 1, a + 1});
      }
    return m;
  };
  for (int folds : {2, 4, 6})
    for (std::size_t quads : {100u, 400u}) {
      vq::Quadrangulation q = automatic(accordion(folds, 1.0), quads);
      const std::string where = std::to_string(folds) + " folds, " + std::to_string(quads) + " quads";
      EXPECT_EQ(q.statistics.faces_by_degree.size(), 1u) << where;
      EXPECT_GT(q.statistics.faces_by_degree[4], quads / 2) << where;
      EXPECT_EQ(q.statistics.degenerate_faces, 0u) << where;
      NullProgress progress;
      SurfaceStatistics s = surface_statistics(q.tiling, {.self_intersections = false}, progress);
      EXPECT_TRUE(s.manifold) << where;
      EXPECT_EQ(s.euler_characteristic, 1) << where;  // a disk: no hole cut
      EXPECT_EQ(s.boundary_loops, 1u) << where;
    }
}

// Auto mode on an open cylinder: its two rims are isolines, so the tiling is
// a regular grid out to the boundary, with no quad cut open and no
// boundary loop mistaken for a face.
TEST(Quadrangulate, OpenCylinderInAutomaticModeIsARegularGridUpToItsRims) {
  vq::Quadrangulation q = automatic(triangulate(fixtures::open_cylinder(32, 12)), 200);
  EXPECT_EQ(q.singularities, 0u);
  EXPECT_EQ(q.broken_chains, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u) << q.statistics.faces_by_degree.rbegin()->first;
  EXPECT_GT(q.statistics.faces_by_degree.at(4), 150u);
  EXPECT_TRUE(q.statistics.irregular_by_valence.empty());
  EXPECT_EQ(q.statistics.boundary_irregular, 0u);
  EXPECT_EQ(q.statistics.degenerate_faces, 0u);
  EXPECT_EQ(euler_characteristic(q.tiling), 0);
  // Every tiling vertex on a rim lies on the input's rim circle (z = 0 or 1).
  std::size_t on_rims = 0;
  for (const Point3& p : q.tiling.positions) on_rims += std::abs(p[2]) < 1e-6 || std::abs(p[2] - 1) < 1e-6;
  EXPECT_GT(on_rims, 2u * 10u);
}

// A flat annulus with the field held to its rims turns a full turn around
// the hole with no singularity inside: only a conformal map, log z, follows
// such a field, and its quads grow with the radius. The quad density asked
// of the parameterization is then 1 / r (up to scale): radii 1 to 1.6 give
// densities 1.29 to 0.81 of the target's, and the tiling's edges near the
// outer rim are about 1.6 times those near the inner one.
TEST(Quadrangulate, AnnulusTilesWithQuadsGrowingWithTheRadius) {
  TriangleMesh annulus;
  const int rings = 16, sectors = 160;
  const double inner = 1, outer = 1.6;
  for (int i = 0; i <= rings; ++i)
    for (int j = 0; j < sectors; ++j) {
      const double r = inner + (outer - inner) * i / rings, a = 2 * std::numbers::pi * (j + 0.5 * (i % 2)) / sectors;
      annulus.positions.push_back({r * std::cos(a), r * std::sin(a), 0.0});
    }
  auto at = [&](int i, int j) { return Index(i * sectors + (j % sectors)); };
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < sectors; ++j) {
      annulus.triangles.push_back({at(i, j), at(i, j + 1), at(i + 1, j)});
      annulus.triangles.push_back({at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)});
    }
  vq::Quadrangulation q = automatic(annulus, 300);
  EXPECT_EQ(q.singularities, 0u);
  ASSERT_EQ(q.statistics.faces_by_degree.size(), 1u) << q.statistics.faces_by_degree.rbegin()->first;
  EXPECT_EQ(q.statistics.degenerate_faces, 0u);
  EXPECT_NEAR(q.density_range[0], 0.81, 0.08);
  EXPECT_NEAR(q.density_range[1], 1.29, 0.1);
  // Mean length of the tiling's edges with both ends near the inner rim,
  // and near the outer one.
  double length[2] = {0, 0};
  int count[2] = {0, 0};
  for (std::size_t f = 0; f < q.tiling.face_count(); ++f) {
    const Index* face = q.tiling.face(f);
    const std::size_t degree = q.tiling.degree(f);
    for (std::size_t k = 0; k < degree; ++k) {
      const Point3 &a = q.tiling.positions[face[k]], &b = q.tiling.positions[face[(k + 1) % degree]];
      const double ra = std::hypot(a[0], a[1]), rb = std::hypot(b[0], b[1]);
      for (int side = 0; side < 2; ++side) {
        const double rim = side == 0 ? inner : outer;
        if (std::abs(ra - rim) < 0.12 && std::abs(rb - rim) < 0.12) length[side] += norm(sub(a, b)), ++count[side];
      }
    }
  }
  ASSERT_GT(count[0], 20);
  ASSERT_GT(count[1], 20);
  EXPECT_NEAR((length[1] / count[1]) / (length[0] / count[0]), outer / inner, 0.25);
}

namespace varimesh::quadrangulate {
namespace {

// An n x n grid of unit-square quads in the plane z = 0.
PolygonMesh planar_quad_grid(int n) {
  PolygonMesh grid;
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) grid.positions.push_back({double(i), double(j), 0.0});
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      Index a = i * (n + 1) + j, b = a + n + 1;
      Index quad[4] = {a, b, b + 1, a + 1};
      grid.add_face(quad, 4);
    }
  return grid;
}

TEST(Untangle, AFoldedGridVertexIsMovedBackOntoTheSurface) {
  PolygonMesh grid = planar_quad_grid(6);
  const TriangleMesh surface = triangulate(grid);
  ASSERT_EQ(tiling_statistics(grid).degenerate_faces, 0u);
  // Drag an interior vertex past its neighbour and off the plane: its quads
  // get reflex corners or flip.
  const Index dragged = 3 * 7 + 3;
  grid.positions[dragged] = {4.6, 3.2, 0.3};
  ASSERT_GT(tiling_statistics(grid).degenerate_faces, 0u);
  const PolygonMesh before = grid;

  Untangling u = untangle_faces(grid, surface);
  EXPECT_GT(u.bad_before, 0u);
  EXPECT_EQ(u.bad_after, 0u);
  EXPECT_GT(u.moves, 0u);
  EXPECT_EQ(tiling_statistics(grid).degenerate_faces, 0u);
  EXPECT_EQ(grid.face_vertices, before.face_vertices);  // connectivity unchanged
  for (std::size_t v = 0; v < grid.positions.size(); ++v) {
    EXPECT_NEAR(grid.positions[v][2], 0.0, 1e-12) << v;  // the dragged vertex too: moves stay on the surface
    const auto& p = before.positions[v];
    if (p[0] == 0 || p[0] == 6 || p[1] == 0 || p[1] == 6) {
      EXPECT_EQ(grid.positions[v], p) << "boundary vertex " << v << " moved";
    }
  }
}

// Relaxation squares a jittered grid up again on its plane; boundary vertices
// and the vertices along a crease stay where they are.
TEST(Untangle, RelaxationSquaresAJitteredGridAndKeepsCreasesAndBoundaries) {
  PolygonMesh grid = planar_quad_grid(8);
  const TriangleMesh plane = triangulate(grid);
  std::mt19937 random(7);
  std::uniform_real_distribution<double> jitter(-0.25, 0.25);
  for (auto& p : grid.positions)
    if (p[0] > 0 && p[0] < 8 && p[1] > 0 && p[1] < 8) p = {p[0] + jitter(random), p[1] + jitter(random), 0.0};
  const PolygonMesh jittered = grid;
  const double before = tiling_statistics(grid).angle_deviation_mean;
  ClosestPoints on_plane(plane);
  EXPECT_GT(relax_vertices(grid, on_plane, 40, 40), 0u);
  EXPECT_LT(tiling_statistics(grid).angle_deviation_mean, before / 3) << "before " << before;
  EXPECT_EQ(tiling_statistics(grid).degenerate_faces, 0u);
  for (std::size_t v = 0; v < grid.positions.size(); ++v) {
    EXPECT_NEAR(grid.positions[v][2], 0.0, 1e-12);
    const auto& p = jittered.positions[v];
    if (p[0] == 0 || p[0] == 8 || p[1] == 0 || p[1] == 8) {
      EXPECT_EQ(grid.positions[v], p);
    }
  }

  // The same grid folded at a right angle along x = 4: the fold's vertices stay.
  PolygonMesh folded = jittered;
  for (auto& p : folded.positions)
    if (p[0] > 4) p = {4.0, p[1], p[0] - 4.0};
  for (auto& p : folded.positions)
    if (std::abs(p[0] - 4) < 0.3 && p[2] == 0) p[0] = 4;  // the fold line straight
  const PolygonMesh folded_before = folded;
  const TriangleMesh folded_surface = triangulate(folded);
  ClosestPoints on_fold(folded_surface);
  relax_vertices(folded, on_fold, 40, 40);
  for (std::size_t v = 0; v < folded.positions.size(); ++v)
    if (folded_before.positions[v][0] == 4 && folded_before.positions[v][2] == 0) {
      EXPECT_EQ(folded.positions[v], folded_before.positions[v]) << "crease vertex " << v << " moved";
    }
}

// A sheet folded at a right angle along x = 10 (unfolded coordinate s: the
// sheet is (s, y, 0) for s <= 10 and (10, y, s - 10) beyond), and a tiling
// of 2 x 2 quads whose column of vertices nearest the fold runs 0.6 beside it.
TEST(CreaseSnap, TheGridLineBesideAFoldMovesOntoIt) {
  auto on_sheet = [](double s, double y) { return s <= 10 ? Point3{s, y, 0} : Point3{10, y, s - 10}; };
  TriangleMesh sheet = triangulate(planar_quad_grid(20));
  for (auto& p : sheet.positions) p = on_sheet(p[0], p[1]);
  std::vector<std::array<Index, 2>> creases;
  for (Index j = 0; j < 20; ++j) creases.push_back({10 * 21 + j, 10 * 21 + j + 1});
  ASSERT_EQ(sheet.positions[creases[3][0]], (Point3{10, 3, 0}));

  const std::vector<double> columns{0, 2.6, 4.6, 6.6, 8.6, 10.6, 12.6, 14.6, 16.6, 18.6, 20};
  PolygonMesh tiling;
  for (double s : columns)
    for (int y = 0; y <= 20; y += 2) tiling.positions.push_back(on_sheet(s, y));
  for (Index i = 0; i + 1 < Index(columns.size()); ++i)
    for (Index j = 0; j < 10; ++j) {
      const Index a = i * 11 + j, b = a + 11;
      const Index quad[4] = {a, b, b + 1, a + 1};
      tiling.add_face(quad, 4);
    }
  const PolygonMesh before = tiling;

  const vq::CreaseSnapping snapped = vq::snap_to_creases(tiling, sheet, creases, 2.0);
  EXPECT_EQ(snapped.vertices_snapped, 9u);  // the column at s = 10.6 but its two boundary vertices
  EXPECT_EQ(snapped.corners_snapped, 0u);
  EXPECT_EQ(snapped.moves_refused, 0u);
  for (std::size_t v = 0; v < tiling.positions.size(); ++v) {
    const bool beside_the_fold = v / 11 == 5 && v % 11 != 0 && v % 11 != 10;
    if (beside_the_fold) {
      EXPECT_EQ(tiling.positions[v], (Point3{10, before.positions[v][1], 0})) << v;
    } else {
      EXPECT_EQ(tiling.positions[v], before.positions[v]) << v;
    }
  }
  EXPECT_EQ(tiling_statistics(tiling).degenerate_faces, 0u);
}

// A cube tiled by 2 x 2 quads per side with one corner vertex pulled 0.13
// into the top: it goes back onto the corner, where three creases meet.
TEST(CreaseSnap, TheVertexNearestACornerMovesOntoIt) {
  const TriangleMesh cube = triangulate(fixtures::unit_cube());
  std::vector<std::array<Index, 2>> creases;  // vertex pairs one axis apart
  for (Index a = 0; a < Index(cube.positions.size()); ++a)
    for (Index b = a + 1; b < Index(cube.positions.size()); ++b)
      if (norm(sub(cube.positions[a], cube.positions[b])) == 1.0) creases.push_back({a, b});
  ASSERT_EQ(creases.size(), 12u);
  std::vector<std::array<int, 3>> cells;
  for (int x = 0; x < 2; ++x)
    for (int y = 0; y < 2; ++y)
      for (int z = 0; z < 2; ++z) cells.push_back({x, y, z});
  PolygonMesh tiling = fixtures::voxel_surface(cells, false);
  for (auto& p : tiling.positions) p = scale(p, 0.5);
  const auto corner = std::find(tiling.positions.begin(), tiling.positions.end(), Point3{1, 1, 1});
  ASSERT_NE(corner, tiling.positions.end());
  *corner = {0.9, 0.92, 1};
  const PolygonMesh before = tiling;

  const vq::CreaseSnapping snapped = vq::snap_to_creases(tiling, cube, creases, 0.5);
  EXPECT_EQ(snapped.corners_snapped, 8u);  // the other seven were already there
  EXPECT_EQ(*corner, (Point3{1, 1, 1}));
  for (std::size_t v = 0; v < tiling.positions.size(); ++v)
    if (tiling.positions.begin() + std::ptrdiff_t(v) != corner) {
      EXPECT_EQ(tiling.positions[v], before.positions[v]) << v;
    }
  EXPECT_EQ(tiling_statistics(tiling).degenerate_faces, 0u);
}

// A quad tiling with its vertices on a sphere lies inside it by its faces'
// sag; the fit moves the vertices out until the tiling straddles the sphere,
// and the largest distance between the two drops.
TEST(SurfaceFit, ATilingOnASphereComesToStraddleIt) {
  const TriangleMesh sphere = triangulate(fixtures::uv_sphere(90, 180));
  std::vector<std::array<int, 3>> cells;
  for (int x = 0; x < 6; ++x)
    for (int y = 0; y < 6; ++y)
      for (int z = 0; z < 6; ++z) cells.push_back({x, y, z});
  PolygonMesh tiling = fixtures::voxel_surface(cells, false);
  for (auto& p : tiling.positions) p = normalized(sub(p, Point3{3, 3, 3}), {0, 0, 1});
  const PolygonMesh before = tiling;
  NullProgress progress;
  const double distance_before = surface_distance(triangulate(tiling), sphere, progress).hausdorff();
  ClosestPoints on_sphere(sphere);
  EXPECT_EQ(vq::fit_to_surface(tiling, on_sphere, 4), tiling.positions.size());
  const double distance_after = surface_distance(triangulate(tiling), sphere, progress).hausdorff();
  EXPECT_LT(distance_after, 0.75 * distance_before) << distance_before;
  double mean_radius = 0;
  for (const auto& p : tiling.positions) mean_radius += norm(p) / double(tiling.positions.size());
  EXPECT_GT(mean_radius, 1.0);  // outwards, as the faces were inside
  EXPECT_EQ(tiling.face_vertices, before.face_vertices);
  EXPECT_EQ(tiling_statistics(tiling).degenerate_faces, 0u);
  // No sweep, no move.
  PolygonMesh unmoved = before;
  EXPECT_EQ(vq::fit_to_surface(unmoved, on_sphere, 0), 0u);
  EXPECT_EQ(unmoved.positions, before.positions);
}

TEST(Untangle, ASoundTilingIsLeftAsItIs) {
  PolygonMesh grid = planar_quad_grid(4);
  const TriangleMesh surface = triangulate(grid);
  const PolygonMesh before = grid;
  Untangling u = untangle_faces(grid, surface);
  EXPECT_EQ(u.bad_before, 0u);
  EXPECT_EQ(u.moves, 0u);
  EXPECT_EQ(grid.positions, before.positions);
}

}  // namespace
}  // namespace varimesh::quadrangulate

namespace varimesh::quadrangulate {
namespace {

// Pins added as factor updates must give what a fresh factorization of the
// pinned system gives (the update works in the factor's permuted ordering).
TEST(PinnedSolver, UpdatedFactorSolvesLikeAFreshOne) {
  const int n = 30;  // a 30 x 30 grid Laplacian plus a small mass term
  auto index = [&](int i, int j) { return i * n + j; };
  std::vector<Eigen::Triplet<double>> entries;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      double degree = 0.01;
      for (auto [di, dj] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        if (i + di < 0 || i + di >= n || j + dj < 0 || j + dj >= n) continue;
        entries.emplace_back(index(i, j), index(i + di, j + dj), -1.0);
        degree += 1;
      }
      entries.emplace_back(index(i, j), index(i, j), degree);
    }
  Eigen::SparseMatrix<double> system(n * n, n * n);
  system.setFromTriplets(entries.begin(), entries.end());
  Eigen::VectorXd rhs = Eigen::VectorXd::LinSpaced(n * n, -1.0, 2.0);

  PinnedSolver solver(system);
  ASSERT_TRUE(solver.factorize(system));
  Eigen::SparseMatrix<double> pinned = system;
  for (const std::vector<Index>& batch : {std::vector<Index>{0, 17, 450}, std::vector<Index>{899, 3, 600, 601}}) {
    std::vector<std::pair<Index, double>> increments;
    for (Index i : batch) {
      increments.push_back({i, 1e6});
      pinned.coeffRef(i, i) += 1e6;
      rhs(i) += 1e6 * 2.0;  // pinned to 2
    }
    solver.add_to_diagonal(increments);
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> fresh(pinned);
    Eigen::VectorXd expected = fresh.solve(rhs), got = solver.solve(rhs);
    EXPECT_LT((got - expected).norm(), 1e-8 * expected.norm());
    for (Index i : batch) EXPECT_NEAR(got(i), 2.0, 1e-3);
  }
  // A new factorization from the kept analysis drops the updates.
  ASSERT_TRUE(solver.factorize(system));
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> plain(system);
  Eigen::VectorXd expected = plain.solve(rhs);
  EXPECT_LT((solver.solve(rhs) - expected).norm(), 1e-8 * expected.norm());
  // Singular (variable 5 cut loose: its row and column zero): refused, not a crash.
  Eigen::SparseMatrix<double> singular = system;
  for (Eigen::SparseMatrix<double>::InnerIterator it(singular, 5); it; ++it) {
    it.valueRef() = 0;
    singular.coeffRef(5, it.row()) = 0;  // the symmetric entry, already in the pattern
  }
  EXPECT_FALSE(solver.factorize(singular));
}

// A heavier weight on a few energy terms, as the stiffening applies it: the
// factor updated by the terms' columns solves like a fresh factorization of
// the reweighted system.
TEST(PinnedSolver, ProductUpdatesSolveLikeAFreshFactorization) {
  const int n = 20;
  auto index = [&](int i, int j) { return i * n + j; };
  std::vector<Eigen::Triplet<double>> entries;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      entries.emplace_back(index(i, j), index(i, j), 0.01);
      for (auto [di, dj] : {std::pair{1, 0}, {0, 1}}) {
        if (i + di >= n || j + dj >= n) continue;
        const Index a = index(i, j), b = index(i + di, j + dj);
        for (auto [r, c, v] : {std::tuple{a, a, 1.0}, {b, b, 1.0}, {a, b, -1.0}, {b, a, -1.0}}) entries.emplace_back(r, c, v);
      }
    }
  Eigen::SparseMatrix<double> system(n * n, n * n);
  system.setFromTriplets(entries.begin(), entries.end());
  const Eigen::VectorXd rhs = Eigen::VectorXd::LinSpaced(n * n, -1.0, 2.0);

  PinnedSolver solver(system);
  ASSERT_TRUE(solver.factorize(system));
  // Three edge terms made 5, 10 and 3 times heavier (increments 4, 9, 2),
  // the second written with its first variable split in two halves.
  std::vector<PinnedSolver::Column> columns;
  Eigen::SparseMatrix<double> heavier = system;
  for (auto [a, b, increment] : {std::tuple{index(3, 4), index(3, 5), 4.0}, {index(10, 10), index(11, 10), 9.0},
                                 {index(19, 18), index(19, 19), 2.0}}) {
    const double w = std::sqrt(increment);
    if (a == index(10, 10)) columns.push_back({{a, 0.5 * w}, {b, -w}, {a, 0.5 * w}});
    else columns.push_back({{a, w}, {b, -w}});
    heavier.coeffRef(a, a) += increment;
    heavier.coeffRef(b, b) += increment;
    heavier.coeffRef(a, b) -= increment;
    heavier.coeffRef(b, a) -= increment;
  }
  solver.add_products(columns);
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> fresh(heavier);
  const Eigen::VectorXd expected = fresh.solve(rhs), got = solver.solve(rhs);
  EXPECT_LT((got - expected).norm(), 1e-9 * expected.norm());
  // And not what the old system gives.
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> old(system);
  EXPECT_GT((got - old.solve(rhs)).norm(), 1e-3 * expected.norm());
}

}  // namespace
}  // namespace varimesh::quadrangulate

namespace varimesh::quadrangulate {
namespace {

using Faces = std::vector<std::vector<Index>>;

Faces faces_of(const PolygonMesh& m) {
  Faces faces;
  for (std::size_t f = 0; f < m.face_count(); ++f) faces.emplace_back(m.face(f), m.face(f) + m.degree(f));
  return faces;
}

PolygonMesh with_faces(std::vector<Point3> positions, const Faces& faces) {
  PolygonMesh m;
  m.positions = std::move(positions);
  for (const auto& f : faces) m.add_face(f.data(), f.size());
  return m;
}

struct Combinatorics {
  long euler = 0;
  std::size_t boundary_edges = 0, overused_edges = 0;
};

Combinatorics combinatorics(const PolygonMesh& m) {
  std::map<std::pair<Index, Index>, int> uses;
  std::set<Index> used;
  for (std::size_t f = 0; f < m.face_count(); ++f)
    for (std::size_t i = 0; i < m.degree(f); ++i) {
      const Index a = m.face(f)[i], b = m.face(f)[(i + 1) % m.degree(f)];
      ++uses[{std::min(a, b), std::max(a, b)}];
      used.insert(a);
    }
  Combinatorics c;
  c.euler = long(used.size()) - long(uses.size()) + long(m.face_count());
  for (const auto& [edge, n] : uses) {
    c.boundary_edges += n == 1;
    c.overused_edges += n > 2;
  }
  return c;
}

bool all_quads(const PolygonMesh& m) {
  for (std::size_t f = 0; f < m.face_count(); ++f)
    if (m.degree(f) != 4) return false;
  return true;
}

// Quads only, with the Euler characteristic and the border of `before` (no
// T-junction) and no edge shared by more than two faces.
void expect_quads_in_place(const PolygonMesh& tiling, const Combinatorics& before) {
  EXPECT_TRUE(all_quads(tiling));
  const Combinatorics after = combinatorics(tiling);
  EXPECT_EQ(after.euler, before.euler);
  EXPECT_EQ(after.boundary_edges, before.boundary_edges);
  EXPECT_EQ(after.overused_edges, 0u);
}

// The surface of [-1, 1]^3 as n x n quads per side, oriented outward.
PolygonMesh quad_cube(int n) {
  std::map<std::array<long, 3>, Index> index;
  std::vector<Point3> positions;
  auto vertex = [&](std::array<double, 3> p) {
    std::array<long, 3> key{std::lround(p[0] * n), std::lround(p[1] * n), std::lround(p[2] * n)};
    auto [it, added] = index.try_emplace(key, Index(positions.size()));
    if (added) positions.push_back(p);
    return it->second;
  };
  Faces faces;
  for (int axis = 0; axis < 3; ++axis)
    for (double side : {-1.0, 1.0})
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          std::vector<Index> quad;
          for (auto [di, dj] : {std::pair{0, 0}, {1, 0}, {1, 1}, {0, 1}}) {
            std::array<double, 3> p{};
            p[axis] = side;
            p[(axis + 1) % 3] = -1 + 2.0 * (i + di) / n;
            p[(axis + 2) % 3] = -1 + 2.0 * (j + dj) / n;
            quad.push_back(vertex(p));
          }
          const Vector3 normal = cross(sub(positions[quad[1]], positions[quad[0]]), sub(positions[quad[2]], positions[quad[0]]));
          if (normal[axis] * side < 0) std::reverse(quad.begin(), quad.end());
          faces.push_back(quad);
        }
  return with_faces(positions, faces);
}

TEST(RepairNonQuads, LeavesAPureQuadTilingAlone) {
  PolygonMesh grid = planar_quad_grid(4);
  const PolygonMesh before = grid;
  Repair r = repair_non_quads(grid);
  EXPECT_EQ(r.bad_faces, 0u);
  EXPECT_EQ(r.patches, 0u);
  EXPECT_EQ(grid.face_vertices, before.face_vertices);
  EXPECT_EQ(grid.positions, before.positions);
}

TEST(RepairNonQuads, SplitsAHexagonAlongItsShortestDiagonal) {
  PolygonMesh grid = planar_quad_grid(4);
  // Quads (1,1) and (1,2) as one hexagon: their shared edge is gone.
  Faces faces = faces_of(grid);
  const Index a = 1 * 5 + 1, b = 2 * 5 + 1;  // corners of quad (1, 1): a, b, b+1, a+1
  faces[1 * 4 + 1] = {a, b, b + 1, b + 2, a + 2, a + 1};
  faces.erase(faces.begin() + (1 * 4 + 2));
  PolygonMesh tiling = with_faces(grid.positions, faces);
  const Combinatorics before = combinatorics(tiling);

  Repair r = repair_non_quads(tiling);
  EXPECT_EQ(r.bad_faces, 1u);
  EXPECT_EQ(r.patches, 1u);
  EXPECT_EQ(r.unrepaired, 0u);
  expect_quads_in_place(tiling, before);
  EXPECT_EQ(tiling.face_count(), 16u);
  EXPECT_EQ(tiling_statistics(tiling).degenerate_faces, 0u);  // the short diagonal: two unit squares again
}

// Many bad faces at once (a badly folded parameterization): every one of
// 1,800 hexagons, each two quads merged, is split back into two quads.
TEST(RepairNonQuads, SplitsEveryOneOfManyHexagons) {
  const int n = 60;
  PolygonMesh grid = planar_quad_grid(n);
  const Combinatorics before = combinatorics(grid);
  Faces faces;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; j += 2) {
      // Quads (i, j) and (i, j + 1) as one hexagon a, b, b+1, b+2, a+2, a+1.
      const Index a = i * (n + 1) + j, b = a + n + 1;
      faces.push_back({a, b, b + 1, b + 2, a + 2, a + 1});
    }
  PolygonMesh tiling = with_faces(grid.positions, faces);
  Repair r = repair_non_quads(tiling);
  EXPECT_EQ(r.bad_faces, std::size_t(n * n / 2));
  EXPECT_EQ(r.unrepaired, 0u);
  expect_quads_in_place(tiling, before);
  EXPECT_EQ(tiling.face_count(), std::size_t(n * n));
  EXPECT_EQ(tiling_statistics(tiling).degenerate_faces, 0u);
}

TEST(RepairNonQuads, PairsTheTrianglesOfTwoDistantCollapsedEdges) {
  PolygonMesh grid = planar_quad_grid(8);
  const TriangleMesh surface = triangulate(grid);
  // Collapse two interior edges far apart: each leaves two triangles that
  // touch at a corner, four odd faces in all, paired through the quads
  // between them.
  Faces faces = faces_of(grid);
  auto collapse = [&](Index keep, Index gone) {
    for (auto& f : faces) {
      std::replace(f.begin(), f.end(), gone, keep);
      f.erase(std::unique(f.begin(), f.end()), f.end());
      if (f.size() > 1 && f.front() == f.back()) f.pop_back();
    }
  };
  collapse(2 * 9 + 2, 2 * 9 + 3);
  collapse(6 * 9 + 5, 6 * 9 + 6);
  PolygonMesh tiling = with_faces(grid.positions, faces);
  ASSERT_EQ(tiling_statistics(tiling).faces_by_degree[3], 4u);
  const Combinatorics before = combinatorics(tiling);

  Repair r = repair_non_quads(tiling);
  EXPECT_EQ(r.bad_faces, 4u);
  EXPECT_EQ(r.unrepaired, 0u);
  EXPECT_GE(r.patches, 1u);
  expect_quads_in_place(tiling, before);
  // The refilled quads are shaped by the untangling, as in the pipeline.
  untangle_faces(tiling, surface);
  EXPECT_EQ(tiling_statistics(tiling).degenerate_faces, 0u);
}

TEST(RepairNonQuads, DropsASlitAndFillsAHoleOfAClosedTiling) {
  PolygonMesh cube = quad_cube(3);
  ASSERT_EQ(combinatorics(cube).euler, 2);
  ASSERT_EQ(combinatorics(cube).boundary_edges, 0u);
  Faces faces = faces_of(cube);
  std::vector<Point3> positions = cube.positions;
  // A face that runs out to a vertex of its own and back: a slit.
  positions.push_back(scale(add(positions[faces[4][0]], positions[faces[4][2]]), 0.5));
  faces[4].insert(faces[4].begin() + 1, {faces[4][1], Index(positions.size() - 1)});
  // A face the contouring dropped: a hole in a closed surface.
  faces.erase(faces.begin() + 20);
  PolygonMesh tiling = with_faces(positions, faces);
  ASSERT_EQ(combinatorics(tiling).boundary_edges, 4u);

  Repair r = repair_non_quads(tiling, {.euler = 2, .closed = true});
  EXPECT_EQ(r.slits, 1u);
  EXPECT_EQ(r.holes, 1u);
  EXPECT_EQ(r.holes_left, 0u);
  EXPECT_EQ(r.unrepaired, 0u);
  expect_quads_in_place(tiling, combinatorics(cube));  // closed again, Euler characteristic 2
  EXPECT_EQ(tiling.face_count(), 54u);
  EXPECT_EQ(tiling.positions.size(), cube.positions.size());  // the slit's vertex is gone

  // Without knowing the input is closed, the hole is a boundary and stays.
  PolygonMesh open = with_faces(positions, faces);
  Repair kept = repair_non_quads(open);
  EXPECT_EQ(kept.holes, 0u);
  EXPECT_EQ(combinatorics(open).boundary_edges, 4u);
}

}  // namespace
}  // namespace varimesh::quadrangulate
