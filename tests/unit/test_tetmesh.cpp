#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <set>

#include "common/error.h"
#include "fixtures/shapes.h"
#include "mesh/adjacency.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/io.h"
#include "mesh/statistics.h"
#include "mesh/validate.h"
#include "mesh/vector_math.h"
#include "tetmesh/features.h"
#include "tetmesh/tetmesh.h"

using namespace varimesh;
namespace vt = varimesh::tetmesh;

namespace {

TriangleMesh cube() { return triangulate(fixtures::unit_cube()); }
TriangleMesh sphere() { return triangulate(fixtures::uv_sphere(16, 24)); }

TetStatistics statistics_of(const TetMesh& mesh) {
  NullProgress progress;
  return tet_statistics(mesh, progress);
}

// Every boundary edge is shared by exactly two boundary facets, in opposite directions.
void expect_closed_oriented_boundary(const TetMesh& mesh) {
  std::map<std::pair<Index, Index>, int> uses;
  for (const auto& f : mesh.boundary_facets)
    for (int k = 0; k < 3; ++k) ++uses[{f[k], f[(k + 1) % 3]}];
  for (const auto& [edge, count] : uses) {
    EXPECT_EQ(count, 1) << "edge " << edge.first << "-" << edge.second << " used twice in one direction";
    EXPECT_EQ(uses.count({edge.second, edge.first}), 1u) << "edge " << edge.first << "-" << edge.second << " on one facet only";
  }
}

double circumradius(const Point3& a, const Point3& b, const Point3& c) {
  const double area2 = norm(cross(sub(b, a), sub(c, a)));
  return norm(sub(b, a)) * norm(sub(c, b)) * norm(sub(a, c)) / (2 * area2);
}

double circumradius(const Point3& a, const Point3& b, const Point3& c, const Point3& d) {
  const Vector3 ab = sub(b, a), ac = sub(c, a), ad = sub(d, a);
  const Vector3 sum = add(add(scale(cross(ac, ad), dot(ab, ab)), scale(cross(ad, ab), dot(ac, ac))), scale(cross(ab, ac), dot(ad, ad)));
  return norm(sum) / (2 * std::abs(dot(ab, cross(ac, ad))));
}

std::string code_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.code() + " @ " + e.where().field;
  }
  return "no error";
}

}  // namespace

TEST(Tetmesh, CubeFeaturesAreEightCornersTwelveCreasesSixPatches) {
  TriangleMesh mesh = cube();
  vt::Features f = vt::detect_features(mesh, build_adjacency(mesh), {});
  EXPECT_EQ(f.feature_vertices.size(), 8u);
  EXPECT_EQ(f.creases.size(), 12u);
  for (const auto& c : f.creases) {
    EXPECT_FALSE(c.cyclic);
    EXPECT_EQ(c.vertices.size(), 2u);
  }
  EXPECT_EQ(f.patch_count, 6u);
  for (Index v : f.feature_vertices) EXPECT_EQ(f.vertex_kind[v], vt::VertexKind::corner);
}

TEST(Tetmesh, SmoothSphereHasNoFeaturesAndOnePatch) {
  TriangleMesh mesh = sphere();
  vt::Features f = vt::detect_features(mesh, build_adjacency(mesh), {});
  EXPECT_TRUE(f.feature_vertices.empty());
  EXPECT_TRUE(f.creases.empty());
  EXPECT_EQ(f.patch_count, 1u);
}

TEST(Tetmesh, GivenSharpEdgesReplaceTheAngleAndFormACyclicCrease) {
  // A cube's four vertical edges' ring: the top square as a cycle.
  TriangleMesh mesh = cube();
  vt::FeatureOptions options;
  vt::Features all = vt::detect_features(mesh, build_adjacency(mesh), {});
  // The top face's border: the four sharp edges whose ends both have the largest z.
  for (const auto& e : all.sharp_edges)
    if (mesh.positions[e[0]][2] > 0.5 && mesh.positions[e[1]][2] > 0.5) options.sharp_edges.push_back(e);
  ASSERT_EQ(options.sharp_edges.size(), 4u);
  vt::Features f = vt::detect_features(mesh, build_adjacency(mesh), options);
  ASSERT_EQ(f.creases.size(), 1u);
  EXPECT_TRUE(f.creases[0].cyclic);
  EXPECT_EQ(f.creases[0].vertices.size(), 4u);
  EXPECT_TRUE(f.feature_vertices.empty());  // every vertex of a cycle has two sharp edges
  EXPECT_EQ(f.patch_count, 2u);             // the top face, and the rest

  options.tip_vertices = {f.creases[0].vertices[0]};  // a cusp splits the cycle there
  vt::Features cusp = vt::detect_features(mesh, build_adjacency(mesh), options);
  ASSERT_EQ(cusp.creases.size(), 1u);
  EXPECT_FALSE(cusp.creases[0].cyclic);
  EXPECT_EQ(cusp.creases[0].vertices.front(), cusp.creases[0].vertices.back());
  EXPECT_EQ(cusp.vertex_kind[options.tip_vertices[0]], vt::VertexKind::cusp);
}

// A sheet with a ridge that is sharp only in its middle: its sharp edges form
// one chain ending in two darts, which a minimum crease length drops; the
// cube's short creases run between corners and stay.
TEST(Tetmesh, ShortCreasesEndingInDartsAreDroppedAndThoseBetweenCornersStay) {
  TriangleMesh sheet;
  // 5 x 17 vertices 0.1 apart; the ridge x = 0 has slopes +-1.5 exp(-(j/3)^2):
  // sharper than 60 degrees for |j| < 3.
  auto at = [](int i, int j) { return Index((i + 2) * 17 + (j + 8)); };
  for (int i = -2; i <= 2; ++i)
    for (int j = -8; j <= 8; ++j) {
      const double x = 0.1 * i, slope = 1.5 * std::exp(-(j / 3.0) * (j / 3.0));
      sheet.positions.push_back({x, 0.1 * j, -slope * std::abs(x)});
    }
  for (int i = -2; i < 2; ++i)
    for (int j = -8; j < 8; ++j) {
      sheet.triangles.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
      sheet.triangles.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
    }
  const TriangleAdjacency adjacency = build_adjacency(sheet);
  vt::FeatureOptions options;
  options.min_crease_length = 0;
  const vt::Features all = vt::detect_features(sheet, adjacency, options);
  std::size_t darts = 0;
  for (Index v : all.feature_vertices) darts += all.vertex_kind[v] == vt::VertexKind::dart;
  ASSERT_EQ(darts, 2u);                 // the ridge's two ends
  ASSERT_EQ(all.creases.size(), 2u);    // the ridge and the sheet's border
  options.min_crease_length = 1.0;      // longer than the ridge's sharp part (0.6)
  const vt::Features kept = vt::detect_features(sheet, adjacency, options);
  ASSERT_EQ(kept.creases.size(), 1u);
  EXPECT_TRUE(kept.creases[0].cyclic);  // the border
  EXPECT_TRUE(kept.feature_vertices.empty());

  TriangleMesh box = cube();
  options.min_crease_length = 5.0;  // longer than every edge of the cube
  const vt::Features cube_features = vt::detect_features(box, build_adjacency(box), options);
  EXPECT_EQ(cube_features.creases.size(), 12u);
  EXPECT_EQ(cube_features.feature_vertices.size(), 8u);
}

// Keeps the perturbation's reports (its moves so far, in order).
class PerturbationReports final : public Progress {
 public:
  void report(std::string_view stage, double, const Figures& figures) override {
    if (stage != "perturbation") return;
    const auto moves = figures.find("moves");
    moves_.push_back(moves == figures.end() ? -1 : moves->second);
  }
  bool cancel_requested() const override { return false; }
  const std::vector<double>& moves() const { return moves_; }

 private:
  std::vector<double> moves_;
};

// The perturbation reports its moves as it goes; a finished mesh's few
// slivers leave its budget mostly unspent.
TEST(Tetmesh, TheSliverPerturbationReportsItsMoves) {
  vt::TetmeshOptions options;
  options.criteria.size = 0.3;
  PerturbationReports progress;
  const vt::TetmeshResult r = vt::tetmesh(sphere(), options, progress);
  ASSERT_GE(r.perturbation_moves_tried, 256u);  // reports come every 256 moves
  ASSERT_GE(progress.moves().size(), 2u);
  EXPECT_EQ(progress.moves().front(), 0);  // the stage begins
  EXPECT_TRUE(std::is_sorted(progress.moves().begin(), progress.moves().end()));
  EXPECT_GT(progress.moves()[1], 0);
  EXPECT_LE(progress.moves().back(), double(r.perturbation_moves_tried));
  EXPECT_LT(r.perturbation_moves_tried, vt::perturbation_move_budget(r.mesh.vertex_count()));
  EXPECT_FALSE(r.perturbation_out_of_moves);
  EXPECT_GE(statistics_of(r.mesh).min_dihedral, 15.0);
}

TEST(Tetmesh, SphereMeshHasNoAngleBelow15AndTheSpheresVolume) {
  vt::TetmeshOptions options;
  options.criteria.size = 0.3;
  options.criteria.approximation = 0.003;
  NullProgress progress;
  // Fine enough that the polyhedron's own volume is within 0.3% of the sphere's.
  vt::TetmeshResult r = vt::tetmesh(triangulate(fixtures::uv_sphere(40, 80)), options, progress);
  TetStatistics s = statistics_of(r.mesh);
  EXPECT_GT(s.tetrahedra, 500u);
  EXPECT_EQ(s.inverted_tetrahedra, 0u);
  EXPECT_GE(s.min_dihedral, 15.0);
  EXPECT_LE(s.max_dihedral, 165.0);
  EXPECT_EQ(s.dihedral_below_15, 0u);
  expect_closed_oriented_boundary(r.mesh);
  EXPECT_NEAR(s.volume, 4.0 / 3.0 * M_PI, 0.01 * 4.0 / 3.0 * M_PI);
  EXPECT_LE(s.max_edge_length, 0.3 * 1.2);  // the perturbation may stretch an edge to 1.2 x the size
  EXPECT_EQ(r.bad_left, 0u);
  EXPECT_EQ(r.mesh.facet_tags.size(), r.mesh.boundary_facets.size());
  for (Index tag : r.mesh.facet_tags) EXPECT_EQ(tag, 0);
}

// A size beyond the model leaves only the approximation and shape criteria:
// still a closed mesh of the cube with its corners (the distance grid keeps
// a spacing of its own instead of one node listing every face).
TEST(Tetmesh, SizesBeyondTheModelStillMeshTheCube) {
  for (double size : {1e6, std::numeric_limits<double>::infinity()}) {
    vt::TetmeshOptions options;
    options.criteria.size = size;
    NullProgress progress;
    vt::TetmeshResult r = vt::tetmesh(cube(), options, progress);
    TetStatistics s = statistics_of(r.mesh);
    EXPECT_GE(s.tetrahedra, 5u) << size;
    EXPECT_EQ(s.inverted_tetrahedra, 0u) << size;
    EXPECT_NEAR(s.volume, 1.0, 0.02) << size;
    expect_closed_oriented_boundary(r.mesh);
  }
}

TEST(Tetmesh, SameSeedGivesTheSameMeshInOneProcess) {
  vt::TetmeshOptions options;
  options.criteria.size = 0.5;
  options.criteria.approximation = 0.02;
  options.seed = 42;
  NullProgress progress;
  const TriangleMesh input = sphere();
  vt::TetmeshResult a = vt::tetmesh(input, options, progress);
  std::vector<std::vector<char>> noise;  // a different heap: CGAL's cell order follows addresses
  for (int i = 1; i < 200; ++i) noise.emplace_back(std::size_t(i * 97 % 1013));
  vt::TetmeshResult b = vt::tetmesh(input, options, progress);
  ASSERT_GT(a.mesh.tets.size(), 50u);
  EXPECT_GT(a.perturbed_vertices + a.batches, 0u);
  EXPECT_EQ(a.mesh.positions, b.mesh.positions);
  EXPECT_EQ(a.mesh.tets, b.mesh.tets);
  EXPECT_EQ(a.mesh.boundary_facets, b.mesh.boundary_facets);
}

TEST(Tetmesh, CubeMeshKeepsItsCornersAndTagsItsPatchesAndCreases) {
  vt::TetmeshOptions options;
  options.criteria.size = 0.35;
  NullProgress progress;
  vt::TetmeshResult r = vt::tetmesh(cube(), options, progress);
  TetStatistics s = statistics_of(r.mesh);
  EXPECT_EQ(s.inverted_tetrahedra, 0u);
  EXPECT_GE(s.min_dihedral, 10.0);
  EXPECT_NEAR(s.volume, 1.0, 0.02);  // flat faces: exact up to the boundary's fit
  expect_closed_oriented_boundary(r.mesh);
  // Every cube corner is a mesh vertex.
  TriangleMesh input = cube();
  for (const auto& corner : input.positions) {
    bool found = false;
    for (const auto& p : r.mesh.positions) found = found || (std::abs(p[0] - corner[0]) + std::abs(p[1] - corner[1]) + std::abs(p[2] - corner[2]) < 1e-12);
    EXPECT_TRUE(found) << corner[0] << " " << corner[1] << " " << corner[2];
  }
  std::set<Index> patches(r.mesh.facet_tags.begin(), r.mesh.facet_tags.end()), creases(r.mesh.edge_tags.begin(), r.mesh.edge_tags.end());
  EXPECT_EQ(patches.size(), 6u);
  EXPECT_EQ(creases.size(), 12u);
  // Each crease is covered exactly by its edges: both ends on the cube edge
  // (two coordinates at 0 or 1), lengths adding up to 1.
  std::map<Index, double> crease_length;
  auto on_cube_edge = [](const Point3& p) {
    int on_face = 0;
    for (double x : p) on_face += x == 0.0 || x == 1.0;
    return on_face >= 2;
  };
  for (std::size_t e = 0; e < r.mesh.feature_edges.size(); ++e) {
    const Point3& a = r.mesh.positions[r.mesh.feature_edges[e][0]];
    const Point3& b = r.mesh.positions[r.mesh.feature_edges[e][1]];
    EXPECT_TRUE(on_cube_edge(a) && on_cube_edge(b)) << "feature edge " << e;
    crease_length[r.mesh.edge_tags[e]] += std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
  }
  for (const auto& [crease, length] : crease_length) EXPECT_NEAR(length, 1.0, 1e-9) << "crease " << crease;
}

// A unit block whose top steps up by 0.04 at x = 0.5: two parallel creases
// (the step's foot and its edge) 0.04 apart, far closer than the size.
TriangleMesh stepped_block(double step) {
  const std::array<std::array<double, 2>, 6> profile{{{0, 0}, {1, 0}, {1, 1 + step}, {0.5, 1 + step}, {0.5, 1}, {0, 1}}};  // (x, z)
  TriangleMesh mesh;
  for (double y : {0.0, 1.0})
    for (const auto& [x, z] : profile) mesh.positions.push_back({x, y, z});
  // The L-shaped ends (y = 0 facing -y, y = 1 facing +y), then the six sides.
  const std::array<std::array<Index, 3>, 4> cap{{{0, 1, 4}, {1, 2, 3}, {1, 3, 4}, {0, 4, 5}}};
  for (const auto& t : cap) {
    mesh.triangles.push_back({t[0], t[2], t[1]});
    mesh.triangles.push_back({Index(t[0] + 6), Index(t[1] + 6), Index(t[2] + 6)});
  }
  for (Index i = 0; i < 6; ++i) {
    const Index j = (i + 1) % 6;
    mesh.triangles.push_back({i, j, Index(j + 6)});
    mesh.triangles.push_back({i, Index(j + 6), Index(i + 6)});
  }
  return mesh;
}

// Two parallel creases far closer than the size: every angle above 15 degrees.
TEST(Tetmesh, CloseParallelCreasesMeshAboveFifteenDegrees) {
  const TriangleMesh block = stepped_block(0.04);
  NullProgress progress;
  ASSERT_EQ(vt::detect_features(block, build_adjacency(block), {}).creases.size(), 18u);
  vt::TetmeshOptions options;
  options.criteria.size = 0.25;
  vt::TetmeshResult r = vt::tetmesh(block, options, progress);
  TetStatistics s = statistics_of(r.mesh);
  EXPECT_EQ(s.inverted_tetrahedra, 0u);
  EXPECT_GE(s.min_dihedral, 15.0);
  EXPECT_NEAR(s.volume, 1.02, 0.01);
  expect_closed_oriented_boundary(r.mesh);
}

// Where two creases run closer than the size, edges between them fail the
// crease topology test; crease points are inserted for it only a spacing
// away from the edge's ends. Before, each insertion halved the spacing on
// couplingdown's step (crease points 0.0007 apart at a size of 0.097): with
// seed 2, 127 tetrahedra under 15 degrees, down to 0.04 (4, at 9.1, after
// that fix; none since slivers are also broken by moving a neighbour).
namespace {
// A model from ../shared/data/meshes, or nullopt when the data is absent.
std::optional<TriangleMesh> shared_model(const std::string& name) {
  std::ifstream file(std::string(VARIMESH_SHARED_DATA) + "/meshes/" + name);
  if (!file) return std::nullopt;
  std::string bytes((std::istreambuf_iterator<char>(file)), {});
  return triangulate(read_geometry(bytes).surface);
}
}  // namespace

TEST(Tetmesh, CloseCreasesDoNotPileUpSliversWhateverTheSeed) {
  const std::optional<TriangleMesh> model = shared_model("couplingdown.off");
  if (!model) GTEST_SKIP() << "no shared data at " << VARIMESH_SHARED_DATA;
  const TriangleMesh& part = *model;
  vt::TetmeshOptions options;
  options.seed = 2;
  NullProgress progress;
  TetStatistics s = statistics_of(vt::tetmesh(part, options, progress).mesh);
  EXPECT_EQ(s.dihedral_below_15, 0u);
  EXPECT_GE(s.min_dihedral, 15.0);
}

// With seed 2 and CGAL's radius criteria the elephant kept one tetrahedron
// at 14.0 degrees that neither the perturbation rounds nor the breaking from
// outside removed; a last, long search for the few slivers left does.
TEST(Tetmesh, LastSliversGetALongerSearch) {
  const std::optional<TriangleMesh> model = shared_model("elephant.off");
  if (!model) GTEST_SKIP() << "no shared data at " << VARIMESH_SHARED_DATA;
  vt::TetmeshOptions options;
  options.seed = 2;
  options.criteria.size_measure = vt::SizeMeasure::radius;
  NullProgress progress;
  const vt::TetmeshResult r = vt::tetmesh(*model, options, progress);
  EXPECT_GT(r.slivers_before_perturbation, 0u);
  const TetStatistics s = statistics_of(r.mesh);
  EXPECT_EQ(s.dihedral_below_15, 0u);
  EXPECT_GE(s.min_dihedral, 15.0);
}

// With edge sizing, crease edges bounded by their length alone and seed 1,
// couplingdown kept one tetrahedron at 11.2 degrees whose four vertices are
// on the surface: no move of one of them removes it without flipping an edge
// of the boundary, which the perturbation's rounds after the held ones now
// allow (the boundary still a disk at every vertex a move touched, its
// vertices on it, its creases uncut). A regression on that seed's path, like
// the test above.
TEST(Tetmesh, ABoundarySliverGoesByAFlip) {
  const std::optional<TriangleMesh> model = shared_model("couplingdown.off");
  if (!model) GTEST_SKIP() << "no shared data at " << VARIMESH_SHARED_DATA;
  vt::TetmeshOptions options;
  options.criteria.facet_radius_edge = 1 / (2 * std::sin(25 * std::numbers::pi / 180));
  options.criteria.crease_approximation = 0;
  NullProgress progress;
  const vt::TetmeshResult r = vt::tetmesh(*model, options, progress);
  const TetStatistics s = statistics_of(r.mesh);
  EXPECT_EQ(s.dihedral_below_15, 0u);
  EXPECT_GE(s.min_dihedral, 15.0);
  expect_closed_oriented_boundary(r.mesh);
}

// Nothing refines after the sliver perturbation: a move there pinched two
// fans of the rotor's boundary together at one vertex (the facet count
// unchanged), and that mesh was returned as a success. Each move must now
// keep the boundary a disk around every vertex it touched.
TEST(Tetmesh, SliverPerturbationKeepsTheBoundaryManifold) {
  const std::optional<TriangleMesh> model = shared_model("rotor.off");
  if (!model) GTEST_SKIP() << "no shared data at " << VARIMESH_SHARED_DATA;
  const TriangleMesh& part = *model;
  NullProgress progress;
  vt::TetmeshResult r;
  try {
    r = vt::tetmesh(part, vt::TetmeshOptions{}, progress);
  } catch (const std::exception& e) {
    FAIL() << "refused before the fix: " << e.what();
  }
  PolygonMesh boundary;
  boundary.positions = r.mesh.positions;
  for (const auto& f : r.mesh.boundary_facets) boundary.add_face(f.data(), 3);
  SurfaceStatistics s = surface_statistics(boundary, {.self_intersections = false}, progress);
  EXPECT_TRUE(s.closed && s.manifold);
  EXPECT_GE(statistics_of(r.mesh).min_dihedral, 15.0);
}

TEST(Tetmesh, BadSurfacesAndParametersAreRefusedWithPreciseErrors) {
  NullProgress progress;
  vt::TetmeshOptions options;
  EXPECT_EQ(code_of([&] { vt::check_surface(triangulate(fixtures::open_cylinder(12, 4)), options, progress); }), "open_surface @ ");
  EXPECT_EQ(code_of([&] { vt::check_surface(triangulate(fixtures::non_manifold_fan()), options, progress); }).substr(0, 12), "non_manifold");
  EXPECT_EQ(code_of([&] { vt::check_surface(triangulate(fixtures::interpenetrating_cubes()), options, progress); }), "self_intersecting @ input");
  EXPECT_EQ(code_of([&] { vt::check_surface(triangulate(fixtures::cube_with_flipped_face()), options, progress); }).substr(0, 24), "inconsistent_orientation");
  EXPECT_EQ(code_of([&] { vt::check_surface(TriangleMesh{}, options, progress); }), "empty @ input");
  vt::TetmeshOptions tiny = options;
  tiny.criteria.size = 1e-4;  // about 10^13 vertices
  EXPECT_EQ(code_of([&] { vt::check_surface(cube(), tiny, progress); }), "invalid_parameter @ params.size");
  vt::TetmeshOptions bad_edge = options;
  bad_edge.features.sharp_edges = {{0, 1000}};
  EXPECT_EQ(code_of([&] { vt::check_surface(cube(), bad_edge, progress); }), "invalid_parameter @ params.sharp_edges[0]");
  vt::TetmeshOptions bad_tip = options;
  bad_tip.features.tip_vertices = {-3};
  EXPECT_EQ(code_of([&] { vt::check_surface(cube(), bad_tip, progress); }), "invalid_parameter @ params.tip_vertices[0]");
  vt::TetmeshOptions short_sizes = options;
  short_sizes.criteria.sizing.vertex_sizes = {0.1, 0.1};
  EXPECT_EQ(code_of([&] { vt::check_surface(cube(), short_sizes, progress); }), "invalid_parameter @ params.sizing.vertex_sizes");
  vt::TetmeshOptions negative_size = options;
  negative_size.criteria.sizing.vertex_sizes.assign(8, 0.2);
  negative_size.criteria.sizing.vertex_sizes[3] = -1;
  EXPECT_EQ(code_of([&] { vt::check_surface(cube(), negative_size, progress); }), "invalid_parameter @ params.sizing.vertex_sizes[3]");
  vt::TetmeshOptions tiny_features = options;
  tiny_features.criteria.sizing.feature_size = 1e-5;  // the creases alone need too many vertices
  tiny_features.criteria.sizing.growth = 0.01;
  EXPECT_EQ(code_of([&] { vt::check_surface(cube(), tiny_features, progress); }), "invalid_parameter @ params.sizing");

  // Found by a sanitized sweep of the daemon with absurd parameters:
  // a size whose estimate is past any integer is refused with a readable count,
  vt::TetmeshOptions vanishing = options;
  vanishing.criteria.size = 1e-300;
  try {
    vt::check_surface(cube(), vanishing, progress);
    ADD_FAILURE() << "size 1e-300 must be refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where().field, "params.size");
    EXPECT_NE(std::string(e.what()).find("more than 1e308 vertices"), std::string::npos) << e.what();
  }
  // an ε below rounding is refused at once (it ran to the vertex cap),
  vt::TetmeshOptions exact = options;
  exact.criteria.approximation = 1e-300;
  EXPECT_EQ(code_of([&] { vt::check_surface(cube(), exact, progress); }), "invalid_parameter @ params.approximation");
  // a cube far from the origin (as in UTM coordinates) is admitted: its volume
  // estimate cancelled to about 10^18 vertices,
  TriangleMesh far = cube();
  for (Point3& p : far.positions)
    for (double& c : p) c += 1e9;
  EXPECT_EQ(code_of([&] { vt::check_surface(far, options, progress); }), "no error");
  // and coordinates whose areas overflow are refused.
  TriangleMesh huge = cube();
  for (Point3& p : huge.positions)
    for (double& c : p) c *= 1e200;
  EXPECT_EQ(code_of([&] { vt::check_surface(huge, options, progress); }), "coordinate_out_of_range @ ");
}

// A very coarse torus (4 x 3 segments: wedges of about 50 degrees between
// twisted quads) stalls the refinement with boundary facets failing the disk
// condition; the boundary facets then did not form a manifold, and that
// broken mesh was returned as a success. It is refused now, naming the
// sharpest edge. The same ring at 8 x 6 meshes.
// A vertex cap that stops refinement (here an ε of 0.2% of the radius) leaves
// thousands of slivers: the perturbation, meant for the few a finished mesh
// keeps, worked on them for more than 5 minutes. The mesh comes back as
// refinement left it, and says so.
TEST(Tetmesh, AVertexCapLeavesTheMeshAsRefinementLeftIt) {
  NullProgress progress;
  vt::TetmeshOptions options;
  options.criteria.approximation = 0.002;
  options.max_vertices = 3000;
  const vt::TetmeshResult r = vt::tetmesh(triangulate(fixtures::uv_sphere(12, 24)), options, progress);
  EXPECT_TRUE(r.hit_vertex_cap);
  EXPECT_GT(r.bad_left, 0u);
  EXPECT_GT(r.slivers_before_perturbation, 100u);
  EXPECT_EQ(r.perturbed_vertices, 0u);
  EXPECT_EQ(r.seconds.perturbation, 0.0);
  EXPECT_FALSE(r.mesh.tets.empty());
}

TEST(Tetmesh, AnUnrecoverableBoundaryIsRefusedNotReturnedBroken) {
  NullProgress progress;
  vt::TetmeshOptions options;
  try {
    vt::tetmesh(triangulate(fixtures::torus(4, 3)), options, progress);
    ADD_FAILURE() << "the 4 x 3 torus must be refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "unrecoverable_boundary");
    EXPECT_EQ(e.where().field, "input");
    EXPECT_NE(std::string(e.what()).find("sharpest dihedral angle is 50.8 degrees"), std::string::npos) << e.what();
  }
  // The vertex cap stopping refinement first names the cap.
  vt::TetmeshOptions capped = options;
  capped.max_vertices = 400;  // with the crease tubes, refinement stalls below 800
  try {
    vt::tetmesh(triangulate(fixtures::torus(4, 3)), capped, progress);
    ADD_FAILURE() << "the capped 4 x 3 torus must be refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code() + " @ " + e.where().field, "unrecoverable_boundary @ params.max_vertices");
  }
  const vt::TetmeshResult r = vt::tetmesh(triangulate(fixtures::torus(8, 6)), options, progress);
  EXPECT_EQ(r.bad_left, 0u);
  EXPECT_FALSE(r.mesh.boundary_facets.empty());
  // Without the manifold criterion a vertex may join several fans: only the
  // edges must close up, and the cube meshes.
  vt::TetmeshOptions loose = options;
  loose.criteria.manifold = false;
  EXPECT_FALSE(vt::tetmesh(cube(), loose, progress).mesh.tets.empty());
}

// Wedges of 50 to 56 degrees stalled the refinement (no Steiner point could
// mend the facets joining the two patches across the wedge) and were refused;
// the tube around an acute crease lets them mesh. A 45-degree wedge still
// stalls, and a boundary that then closes but strays is refused too.
TEST(Tetmesh, AcuteWedgesMeshWithTheirBoundaryOnTheInput) {
  NullProgress progress;
  vt::TetmeshOptions options;
  for (double apex : {80.0, 50.0}) {  // wedges of 50 degrees: two, then one (and two of 65)
    SCOPED_TRACE(apex);
    const TriangleMesh prism = triangulate(fixtures::triangular_prism(apex, 0.5));
    const vt::TetmeshResult r = vt::tetmesh(prism, options, progress);
    EXPECT_EQ(r.bad_left, 0u);
    const PolygonMesh boundary = boundary_surface(r.mesh);
    EXPECT_TRUE(is_closed_manifold(boundary));
    const double diagonal = bounding_box_diagonal(prism.positions);
    EXPECT_LT(surface_distance(triangulate(boundary), prism, progress, 20'000).hausdorff(), 1e-9 * diagonal);
    EXPECT_LT(r.crease_deviation, 1e-9 * diagonal);
    const TetStatistics s = statistics_of(r.mesh);
    EXPECT_GE(s.min_dihedral, 15.0);
    EXPECT_LE(s.max_dihedral, 165.0);
  }
  // Refused before the sliver perturbation, which would only spend its moves
  // on it (a stalled sphere beside a 37-degree wedge took 94 s of them).
  PerturbationReports reports;
  try {
    vt::tetmesh(triangulate(fixtures::triangular_prism(45, 0.5)), options, reports);
    ADD_FAILURE() << "the 45-degree wedge must be refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code() + " @ " + e.where().field, "unrecoverable_boundary @ input");
    EXPECT_NE(std::string(e.what()).find("sharpest dihedral angle is 45.0 degrees"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(reports.moves().empty());
}

// Nothing refines after the sliver perturbation, and a move beside the
// 64-degree crease of this prism folded boundary facets across it: the
// mesh came out with every criterion met and its boundary 1% of the
// diagonal off the input. Moves now keep every boundary facet they reshape
// within ε of the surface (or no farther than before).
TEST(Tetmesh, SliverPerturbationKeepsFacetsAcrossCreasesOnTheSurface) {
  NullProgress progress;
  vt::TetmeshOptions options;
  options.criteria.size = 0.08;
  const TriangleMesh prism = triangulate(fixtures::triangular_prism(52, 1.0));
  const vt::TetmeshResult r = vt::tetmesh(prism, options, progress);
  EXPECT_EQ(r.bad_left, 0u);
  EXPECT_LT(surface_distance(triangulate(boundary_surface(r.mesh)), prism, progress, 20'000).hausdorff(),
            1e-9 * bounding_box_diagonal(prism.positions));
  EXPECT_GE(statistics_of(r.mesh).min_dihedral, 15.0);
}

TEST(Tetmesh, CreaseAnglesAreTheDihedralAnglesInsideTheVolume) {
  const TriangleMesh prism = triangulate(fixtures::triangular_prism(50, 0.5));
  const vt::Features f = vt::detect_features(prism, build_adjacency(prism), {});
  ASSERT_EQ(f.crease_angle.size(), f.creases.size());
  std::multiset<long> angles;
  for (double a : f.crease_angle) angles.insert(std::lround(a * 10));
  // Three side edges (50, 65, 65) and the six end edges (90).
  EXPECT_EQ(angles, (std::multiset<long>{500, 650, 650, 900, 900, 900, 900, 900, 900}));
  // The mesher accepts an inward-facing surface too: the same angles, not 360 minus them.
  TriangleMesh inward = prism;
  for (auto& t : inward.triangles) std::swap(t[1], t[2]);
  const vt::Features g = vt::detect_features(inward, build_adjacency(inward), {});
  std::multiset<long> inward_angles;
  for (double a : g.crease_angle) inward_angles.insert(std::lround(a * 10));
  EXPECT_EQ(inward_angles, angles);
}

// Distance from a point of the unit cube to the nearest of its 12 edges.
double distance_to_cube_edges(const Point3& p) {
  double best = 1e9;
  for (int j = 0; j < 3; ++j)
    for (int k = j + 1; k < 3; ++k)
      for (double a : {0.0, 1.0})
        for (double b : {0.0, 1.0}) best = std::min(best, std::hypot(p[j] - a, p[k] - b));
  return best;
}

TEST(Tetmesh, SizingGrowsFromTheCreasesAndEveryEdgeKeepsItsLocalSize) {
  vt::TetmeshOptions options;
  options.criteria.size = 0.4;
  options.criteria.sizing.feature_size = 0.1;
  options.criteria.sizing.growth = 0.6;
  options.perturb = false;  // it may stretch an edge to 1.2 x the size; refinement alone meets it
  NullProgress progress;
  vt::TetmeshResult graded = vt::tetmesh(cube(), options, progress);
  ASSERT_EQ(graded.bad_left, 0u);
  for (const auto& tet : graded.mesh.tets)
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) {
        const Point3& a = graded.mesh.positions[tet[i]];
        const Point3& b = graded.mesh.positions[tet[j]];
        const Point3 mid{(a[0] + b[0]) / 2, (a[1] + b[1]) / 2, (a[2] + b[2]) / 2};
        const double allowed = std::min(0.4, 0.1 + 0.6 * distance_to_cube_edges(mid));
        ASSERT_LE(std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]), allowed * (1 + 1e-9));
      }
  options.criteria.sizing = {};
  vt::TetmeshResult uniform = vt::tetmesh(cube(), options, progress);
  EXPECT_GT(graded.mesh.positions.size(), uniform.mesh.positions.size());
}

// Size by radius (CGAL's facet_size and cell_size): every tetrahedron's
// circumsphere and every boundary facet's circumcircle (no wider than its
// surface Delaunay ball) within those of the regular elements of edge size,
// with fewer vertices than the edge bound needs at the same size.
TEST(Tetmesh, SizeByRadiusBoundsTheRadiiAndNeedsFewerVertices) {
  vt::TetmeshOptions options;
  options.criteria.size = 0.3;
  options.perturb = false;  // refinement meets the criteria; the perturbation may stretch them
  options.criteria.size_measure = vt::SizeMeasure::radius;
  NullProgress progress;
  vt::TetmeshResult by_radius = vt::tetmesh(cube(), options, progress);
  ASSERT_EQ(by_radius.bad_left, 0u);
  const auto& p = by_radius.mesh.positions;
  double largest_cell = 0, largest_facet = 0;
  for (const auto& tet : by_radius.mesh.tets)
    largest_cell = std::max(largest_cell, circumradius(p[tet[0]], p[tet[1]], p[tet[2]], p[tet[3]]));
  for (const auto& f : by_radius.mesh.boundary_facets) largest_facet = std::max(largest_facet, circumradius(p[f[0]], p[f[1]], p[f[2]]));
  EXPECT_LE(largest_cell, 0.3 * std::sqrt(6.0) / 4 * (1 + 1e-9));
  EXPECT_LE(largest_facet, 0.3 / std::sqrt(3.0) * (1 + 1e-9));
  // ... and these bounds, not stricter ones, decide (0.96 and 0.95 of them).
  EXPECT_GT(largest_cell, 0.85 * 0.3 * std::sqrt(6.0) / 4);
  EXPECT_GT(largest_facet, 0.85 * 0.3 / std::sqrt(3.0));
  TetStatistics s = statistics_of(by_radius.mesh);
  EXPECT_NEAR(s.volume, 1.0, 1e-6);
  EXPECT_GT(s.max_edge_length, 0.3);  // well-shaped elements may reach past the size

  options.criteria.size_measure = vt::SizeMeasure::edge;
  vt::TetmeshResult by_edge = vt::tetmesh(cube(), options, progress);
  EXPECT_LT(double(by_radius.mesh.positions.size()), 0.9 * double(by_edge.mesh.positions.size()));
}

// A closed cylinder (a prism over a regular polygon): two cyclic creases
// around its rims, curved at the scale of the size.
TriangleMesh capped_cylinder(int sides, double radius, double height) {
  PolygonMesh m;
  for (double z : {0.0, height})
    for (int i = 0; i < sides; ++i) {
      const double a = 2 * std::numbers::pi * i / sides;
      m.positions.push_back({radius * std::cos(a), radius * std::sin(a), z});
    }
  std::vector<Index> bottom, top;
  for (int i = 0; i < sides; ++i) {
    bottom.push_back(Index(sides - 1 - i));
    top.push_back(Index(sides + i));
    const Index quad[4] = {Index(i), Index((i + 1) % sides), Index(sides + (i + 1) % sides), Index(sides + i)};
    m.add_face(quad, 4);
  }
  m.add_face(bottom.data(), bottom.size());
  m.add_face(top.data(), top.size());
  return triangulate(m);
}

std::size_t crease_vertex_count(const TetMesh& mesh) {
  std::set<Index> vertices;
  for (const auto& e : mesh.feature_edges) vertices.insert({e[0], e[1]});
  return vertices.size();
}

TEST(Tetmesh, CreaseEdgesTakeTheirOwnDistanceBoundOrNone) {
  const TriangleMesh cylinder = capped_cylinder(48, 1.0, 1.0);
  vt::TetmeshOptions options;
  options.criteria.size = 0.6;
  // Loose for the facets, so that the rims' own bound (or the size) decides
  // their chords: a chord of a unit circle strays by about length² / 8.
  options.criteria.approximation = 0.1;
  NullProgress progress;
  EXPECT_EQ(vt::tetmesh(cylinder, options, progress).crease_approximation, 0.1);  // unset: the surface's ε
  options.criteria.crease_approximation = 0.004;
  const vt::TetmeshResult tight = vt::tetmesh(cylinder, options, progress);
  EXPECT_EQ(tight.creases, 2u);
  EXPECT_EQ(tight.crease_approximation, 0.004);
  options.criteria.crease_approximation = 0.015;
  const vt::TetmeshResult looser = vt::tetmesh(cylinder, options, progress);
  options.criteria.crease_approximation = 0;  // none: as CGAL 5.5's edge criteria
  const vt::TetmeshResult lengths_only = vt::tetmesh(cylinder, options, progress);
  EXPECT_TRUE(std::isinf(lengths_only.crease_approximation));
  for (const vt::TetmeshResult* r : {&tight, &looser, &lengths_only}) {
    EXPECT_EQ(r->bad_left, 0u) << r->crease_approximation;
    expect_closed_oriented_boundary(r->mesh);
  }
  // Chords of at most about 0.18, 0.35 and 0.6 (the size); the facets' shape
  // and the disk condition ask for more than the last (45 crease vertices in
  // all, against 53 and 123).
  const std::size_t on_tight = crease_vertex_count(tight.mesh), on_looser = crease_vertex_count(looser.mesh),
                    on_lengths_only = crease_vertex_count(lengths_only.mesh);
  EXPECT_GT(double(on_tight), 1.3 * double(on_looser)) << on_tight << " " << on_looser;
  EXPECT_GT(on_looser, on_lengths_only);
  EXPECT_LT(tight.crease_deviation, looser.crease_deviation);
  EXPECT_LT(looser.crease_deviation, lengths_only.crease_deviation);

  vt::TetmeshOptions bad = options;
  for (double value : {-1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(), 1e-300}) {
    bad.criteria.crease_approximation = value;
    EXPECT_EQ(code_of([&] { vt::check_surface(cylinder, bad, progress); }), "invalid_parameter @ params.crease_approximation")
        << value;
  }
}

// A tip on a smooth surface is a feature vertex: the mesh has a vertex
// exactly there, which no optimisation moves.
TEST(Tetmesh, ATipVertexIsAMeshVertex) {
  const TriangleMesh ball = sphere();
  const Index tip = 100;  // on the sphere, off its poles
  vt::TetmeshOptions options;
  options.criteria.size = 0.5;
  NullProgress progress;
  auto nearest = [&](const TetMesh& mesh) {
    double d = std::numeric_limits<double>::infinity();
    for (const Point3& p : mesh.positions) d = std::min(d, norm(sub(p, ball.positions[tip])));
    return d;
  };
  const vt::TetmeshResult plain = vt::tetmesh(ball, options, progress);
  EXPECT_GT(nearest(plain.mesh), 1e-6);
  options.features.tip_vertices = {tip};
  const vt::TetmeshResult tipped = vt::tetmesh(ball, options, progress);
  EXPECT_EQ(tipped.feature_vertices, 1u);
  EXPECT_EQ(nearest(tipped.mesh), 0.0);
  expect_closed_oriented_boundary(tipped.mesh);
}

// Without the topology criterion a boundary facet may join vertices of two
// patches (it is still held to ε); with it, each facet's vertices lie on one
// patch unless the facet is within ε/10 of the surface. Either way the mesh
// meets its criteria; the flag changes which facets refinement splits.
TEST(Tetmesh, TheTopologyCriterionCanBeTurnedOff) {
  vt::TetmeshOptions options;
  options.criteria.size = 0.5;
  NullProgress progress;
  const vt::TetmeshResult with = vt::tetmesh(cube(), options, progress);
  options.criteria.topology = false;
  const vt::TetmeshResult without = vt::tetmesh(cube(), options, progress);
  for (const vt::TetmeshResult* r : {&with, &without}) {
    EXPECT_EQ(r->bad_left, 0u);
    expect_closed_oriented_boundary(r->mesh);
    EXPECT_NEAR(statistics_of(r->mesh).volume, 1.0, 2e-3);  // facets may cut a crease within ε
  }
  EXPECT_NE(without.mesh.positions, with.mesh.positions);
}

TEST(Tetmesh, PerVertexSizesRefineWhereTheyAreSmall) {
  vt::TetmeshOptions options;
  options.criteria.size = 0.6;
  options.criteria.approximation = 0.05;
  const TriangleMesh input = sphere();
  for (const auto& p : input.positions) options.criteria.sizing.vertex_sizes.push_back(p[2] > 0 ? 0.2 : 0.6);
  NullProgress progress;
  vt::TetmeshResult r = vt::tetmesh(input, options, progress);
  auto count = [](const TetMesh& mesh, double sign) {
    std::size_t n = 0;
    for (const auto& p : mesh.positions) n += sign * p[2] > 0.6;
    return n;
  };
  // The mean edge of the tetrahedra with every corner under z = -0.6 (a
  // length, steadier than the few vertices counted there).
  auto mean_edge_below = [](const TetMesh& mesh) {
    double total = 0;
    std::size_t edges = 0;
    for (const auto& tet : mesh.tets) {
      if (!std::all_of(tet.begin(), tet.end(), [&](Index v) { return mesh.positions[v][2] < -0.6; })) continue;
      for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j) total += norm(sub(mesh.positions[tet[i]], mesh.positions[tet[j]])), ++edges;
    }
    return edges > 0 ? total / double(edges) : 0.0;
  };
  options.criteria.sizing = {};
  vt::TetmeshResult uniform = vt::tetmesh(input, options, progress);
  // Three times finer above: about 27 times the vertices there. Below, the
  // edges are about two thirds of the uniform mesh's (the grading, Lipschitz
  // 1, reaches there through the inside); sizes of 0.2 everywhere would
  // give under half.
  EXPECT_GT(count(r.mesh, 1), 5 * count(uniform.mesh, 1)) << count(r.mesh, 1) << " vs " << count(uniform.mesh, 1);
  ASSERT_GT(mean_edge_below(uniform.mesh), 0);
  EXPECT_GT(mean_edge_below(r.mesh), 0.55 * mean_edge_below(uniform.mesh)) << mean_edge_below(r.mesh) << " vs " << mean_edge_below(uniform.mesh);
}

// Refinement puts vertices where the surface needs them (ε on a thin tube);
// the optimisation keeps that density (the dynamic sizing) and keeps facets
// near the surface. When it spread the vertices back to uniform, every round
// of passes pulled facets off the surface and the next refinement added more
// vertices: 1.5 times those of refinement alone here, 3 times on the shared
// elephant (1.2 and 1.1 times now).
TEST(Tetmesh, OptimisationAddsFewVerticesToThoseTheRefinementNeeded) {
  const TriangleMesh tube = triangulate(fixtures::torus(64, 16, 2.0, 0.25));
  vt::TetmeshOptions options;
  options.criteria.size = 0.6;
  options.criteria.approximation = 0.016;
  NullProgress progress;
  vt::TetmeshOptions refinement_only = options;
  refinement_only.passes_per_batch = refinement_only.final_passes = 0;
  refinement_only.perturb = false;
  const vt::TetmeshResult refined = vt::tetmesh(tube, refinement_only, progress);
  const vt::TetmeshResult optimised = vt::tetmesh(tube, options, progress);
  ASSERT_GT(refined.mesh.positions.size(), 500u);
  EXPECT_LE(double(optimised.mesh.positions.size()), 1.35 * double(refined.mesh.positions.size()));
  TetStatistics s = statistics_of(optimised.mesh);
  EXPECT_GE(s.min_dihedral, 15.0);
  EXPECT_EQ(optimised.bad_left, 0u);
}
