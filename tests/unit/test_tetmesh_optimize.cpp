// Natural-ODT on hand-built triangulations (section 2.5.2.8): the update is
// the minimiser of the ODT energy of a vertex's star.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <random>

#include "common/progress.h"
#include "fixtures/shapes.h"
#include "mesh/adjacency.h"
#include "mesh/convert.h"
#include "mesh/vector_math.h"
#include "tetmesh/domain.h"
#include "tetmesh/features.h"
#include "tetmesh/triangulation.h"

using namespace varimesh;
using namespace varimesh::tetmesh;

namespace {

// A cube of half-side 10 around everything: every circumcentre below is inside.
struct BigBox {
  TriangleMesh surface = triangulate(fixtures::unit_cube());
  Features features;
  std::unique_ptr<Domain> domain;
  BigBox() {
    for (auto& p : surface.positions)
      for (double& x : p) x = 20 * x - 10;  // the unit cube is [0, 1]³
    features = detect_features(surface, build_adjacency(surface), FeatureOptions{});
    domain = std::make_unique<Domain>(surface, features);
  }
};

VertexHandle add(Delaunay& dt, const Point3& p, Site site) {
  VertexHandle v = dt.insert(to_cgal(p));
  v->info().site = site;
  v->info().serial = Index(dt.number_of_vertices());
  return v;
}

// Σ_T |T| / 20 Σ_{i<j} |x_i − x_j|² over all finite cells.
double odt_energy(const Delaunay& dt) {
  double energy = 0;
  for (CellHandle c : dt.finite_cell_handles()) {
    double spokes = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) spokes += CGAL::squared_distance(c->vertex(i)->point(), c->vertex(j)->point());
    energy += std::abs(CGAL::volume(c->vertex(0)->point(), c->vertex(1)->point(), c->vertex(2)->point(), c->vertex(3)->point())) * spokes / 20;
  }
  return energy;
}

}  // namespace

TEST(Nodt, VertexWhoseNeighboursLieOnASphereMovesToItsCentre) {
  BigBox box;
  Delaunay dt;
  // Fixed neighbours on a sphere of radius 1 around (0.3, -0.2, 0.1), in no symmetric pattern.
  const Point3 centre{0.3, -0.2, 0.1};
  std::mt19937_64 rng(7);
  std::normal_distribution<double> gauss(0, 1);
  for (int i = 0; i < 40; ++i) {
    Vector3 d{gauss(rng), gauss(rng), gauss(rng)};
    const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    add(dt, {centre[0] + d[0] / n, centre[1] + d[1] / n, centre[2] + d[2] / n}, Site::feature);
  }
  VertexHandle free = add(dt, {centre[0] + 0.15, centre[1] - 0.1, centre[2] + 0.05}, Site::interior);
  // Its star is the whole ball: every neighbour is on the sphere.
  std::vector<VertexHandle> neighbours;
  dt.finite_adjacent_vertices(free, std::back_inserter(neighbours));
  ASSERT_EQ(neighbours.size(), 40u);

  for (int pass = 0; pass < 3; ++pass) nodt_pass(dt, *box.domain, 45, 95, false);
  const Point3 p = to_point(free->point());
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(p[k], centre[k], 1e-9) << "coordinate " << k;
}

TEST(Nodt, NoPassIncreasesTheOdtEnergy) {
  BigBox box;
  Delaunay dt;
  // A fixed 6 x 6 x 6 shell around jittered free vertices.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> jitter(-0.12, 0.12);
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      for (int k = 0; k < 6; ++k) {
        const bool shell = i == 0 || j == 0 || k == 0 || i == 5 || j == 5 || k == 5;
        const Point3 p{i + (shell ? 0 : jitter(rng)), j + (shell ? 0 : jitter(rng)), k + (shell ? 0 : jitter(rng))};
        add(dt, {p[0] * 0.3 - 0.75, p[1] * 0.3 - 0.75, p[2] * 0.3 - 0.75}, shell ? Site::feature : Site::interior);
      }
  double before = odt_energy(dt);
  for (int pass = 0; pass < 6; ++pass) {
    PassResult r = nodt_pass(dt, *box.domain, 45, 95, true);
    const double after = odt_energy(dt);
    EXPECT_LE(after, before * (1 + 1e-12)) << "pass " << pass << " moved " << r.moved;
    if (pass == 0) {
      EXPECT_GT(r.moved, 0u);
    }
    before = after;
  }
}

// A crease vertex off the middle of its two crease neighbours moves towards
// the middle; where that would stretch the edge behind it past the size, it
// stays (refinement would only split that edge again).
TEST(Nodt, CreaseVertexDoesNotStretchACreaseEdgePastTheSize) {
  BigBox box;
  const Domain::CreaseHit hit = box.domain->closest_crease({0, -10, -10});
  ASSERT_GE(hit.crease, 0);
  struct Star {
    Delaunay dt;
    VertexHandle moving;
  };
  // Crease neighbours at x = ±4 (locked: this pass leaves them), the moving
  // vertex at x = -2, and fixed points on the two faces and inside, all
  // symmetric about x = 0.
  // `behind`: the neighbour at x = -4, on the crease or a fixed vertex with
  // that input vertex index (a corner counts when it ends the crease).
  struct Neighbour {
    Site site;
    Index feature;
  };
  const Neighbour on_crease{Site::crease, hit.crease};
  auto build = [&](Star& star, Neighbour behind = {Site::crease, -1}) {
    if (behind.feature < 0) behind = on_crease;
    for (double x : {-4.0, 4.0}) {
      VertexHandle end = add(star.dt, {x, -10, -10}, x < 0 ? behind.site : Site::crease);
      end->info().feature = x < 0 ? behind.feature : hit.crease;
      end->info().locked = true;
    }
    for (double x : {-6.0, -3.0, 0.0, 3.0, 6.0})
      for (const Point3& p : {Point3{x, -7, -10}, Point3{x, -10, -7}, Point3{x, -7, -7}}) add(star.dt, p, Site::feature);
    for (double x : {-8.0, 8.0}) add(star.dt, {x, -10, -10}, Site::feature);
    star.moving = add(star.dt, {-2, -10, -10}, Site::crease);
    star.moving->info().feature = hit.crease;
  };
  Star free_star;
  build(free_star);
  nodt_pass(free_star.dt, *box.domain, 45, 95, false);
  const Point3 moved = to_point(free_star.moving->point());
  EXPECT_NEAR(moved[1], -10, 1e-9);
  EXPECT_NEAR(moved[2], -10, 1e-9);
  ASSERT_GT(moved[0], -1.5) << "the vertex should move towards the middle of its crease neighbours";
  const double before = 2, after = moved[0] + 4;  // the edge to the neighbour at x = -4

  // A size between the two lengths: the move would make that edge too long.
  ResolvedCriteria tight;
  tight.size = 0.5 * (before + after);
  Star held;
  build(held);
  nodt_pass(held.dt, *box.domain, 45, 95, false, &tight);
  EXPECT_EQ(to_point(held.moving->point())[0], -2);

  // A size above both: the same move as without criteria.
  ResolvedCriteria loose;
  loose.size = 2 * after;
  Star let_go;
  build(let_go);
  nodt_pass(let_go.dt, *box.domain, 45, 95, false, &loose);
  EXPECT_NEAR(to_point(let_go.moving->point())[0], moved[0], 1e-12);

  // The neighbour behind as a corner: held when the corner ends the crease,
  // not when it is some other feature vertex.
  const Crease& crease = box.features.creases[std::size_t(hit.crease)];
  ASSERT_FALSE(crease.cyclic);
  Star corner_end;
  build(corner_end, {Site::feature, crease.vertices.front()});
  nodt_pass(corner_end.dt, *box.domain, 45, 95, false, &tight);
  EXPECT_EQ(to_point(corner_end.moving->point())[0], -2);
  Index elsewhere = 0;
  while (elsewhere == crease.vertices.front() || elsewhere == crease.vertices.back()) ++elsewhere;
  Star other_feature;
  build(other_feature, {Site::feature, elsewhere});
  nodt_pass(other_feature.dt, *box.domain, 45, 95, false, &tight);
  EXPECT_NEAR(to_point(other_feature.moving->point())[0], moved[0], 1e-12);
}

// A flat tetrahedron (two crossing edges 0.1 apart) of feature vertices, in
// a ring of eight feature vertices in its plane and two feature apexes, with
// one free vertex above it, outside its circumsphere (radius 1). Returns its
// corners.
std::array<VertexHandle, 4> add_sliver_of_fixed_vertices(Delaunay& dt) {
  VertexHandle a = add(dt, {-1, 0, 0}, Site::feature), b = add(dt, {1, 0, 0}, Site::feature);
  VertexHandle c = add(dt, {0, -1, 0.1}, Site::feature), d = add(dt, {0, 1, 0.1}, Site::feature);
  for (int r = 0; r < 8; ++r)
    add(dt, {2 * std::cos(r * M_PI / 4 + 0.2), 2 * std::sin(r * M_PI / 4 + 0.2), 0.05}, Site::feature);
  add(dt, {0.02, -0.03, 2.2}, Site::feature);
  add(dt, {-0.03, 0.02, -2.1}, Site::feature);
  add(dt, {0.05, 0.03, 1.25}, Site::interior);
  return {a, b, c, d};
}

// Section 2.5.2.9: a sliver whose four vertices cannot move (here: features)
// is broken by a neighbour moved into its circumsphere.
TEST(SliverPerturbation, ASliverOfFixedVerticesIsBrokenByAMovedNeighbour) {
  BigBox box;
  Delaunay dt;
  const auto [a, b, c, d] = add_sliver_of_fixed_vertices(dt);
  CellHandle sliver;
  int i, j, k, l;
  ASSERT_TRUE(dt.is_cell(a, b, c, d, sliver, i, j, k, l));
  classify(sliver, *box.domain);
  ASSERT_LT(dihedral_range(sliver)[0], 15);
  // The smallest angle of the cells at its corners.
  auto worst_around = [&] {
    double worst = 180;
    for (VertexHandle v : {a, b, c, d}) {
      std::vector<CellHandle> cells;
      dt.finite_incident_cells(v, std::back_inserter(cells));
      for (CellHandle cell : cells) {
        classify(cell, *box.domain);
        worst = std::min(worst, dihedral_range(cell)[0]);
      }
    }
    return worst;
  };
  const double worst_before = worst_around();

  ResolvedCriteria criteria;
  criteria.size = 10;
  NullProgress progress;
  std::mt19937_64 perturbation_rng(1);
  PerturbResult r = perturb_slivers(dt, *box.domain, criteria, 15, perturbation_rng, progress);
  EXPECT_GE(r.broken_from_outside, 1u);
  EXPECT_FALSE(dt.is_cell(a, b, c, d, sliver, i, j, k, l));
  EXPECT_GE(worst_around(), worst_before);
  EXPECT_LE(r.slivers_after, r.slivers_before);
  EXPECT_EQ(r.slivers_after, restricted_quality(dt, 15).slivers);
  EXPECT_GT(r.moves_tried, 0u);
  EXPECT_FALSE(r.out_of_moves);
}

// The moves are budgeted: with none to spend the sliver stays, and the
// result says why; with one, one is tried (the breaking from outside, whose
// first try may or may not remove the sliver).
TEST(SliverPerturbation, StopsWhenItsMovesRunOut) {
  ResolvedCriteria criteria;
  criteria.size = 10;
  NullProgress progress;
  for (std::size_t budget : {0, 1}) {
    SCOPED_TRACE(budget);
    BigBox box;
    Delaunay dt;
    const auto [a, b, c, d] = add_sliver_of_fixed_vertices(dt);
    std::mt19937_64 perturbation_rng(1);
    const PerturbResult r = perturb_slivers(dt, *box.domain, criteria, 15, perturbation_rng, progress, budget);
    EXPECT_EQ(r.moves_tried, budget);
    EXPECT_EQ(r.out_of_moves, r.slivers_after > 0);
    EXPECT_EQ(r.slivers_after, restricted_quality(dt, 15).slivers);
    if (budget == 0) {
      EXPECT_EQ(r.slivers_after, r.slivers_before);
      CellHandle sliver;
      int i, j, k, l;
      EXPECT_TRUE(dt.is_cell(a, b, c, d, sliver, i, j, k, l));
    }
  }
}

// Section 2.5.2.8, variable sizing: each vertex gets the mean length of its
// edges in restricted tetrahedra, lowered only as far as K-Lipschitz needs.
TEST(DynamicSizing, IsTheMeanEdgeLengthLoweredUntilKLipschitz) {
  BigBox box;
  Delaunay dt;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> wide(-4, 4), tight(-0.05, 0.05);
  for (int i = 0; i < 300; ++i) add(dt, {wide(rng), wide(rng), wide(rng)}, Site::interior);
  for (int i = 0; i < 60; ++i) add(dt, {1 + tight(rng), 1 + tight(rng), 1 + tight(rng)}, Site::interior);  // a dense cluster
  for (CellHandle c : dt.finite_cell_handles()) classify(c, *box.domain);
  constexpr double kLipschitz = 0.5;
  update_dynamic_sizing(dt, kLipschitz);

  std::map<Index, std::pair<double, int>> lengths;  // by serial: sum and count of restricted edge lengths
  std::set<std::pair<Index, Index>> seen;
  std::vector<std::pair<VertexHandle, VertexHandle>> edges;
  for (CellHandle c : dt.finite_cell_handles()) {
    if (!c->info().inside) continue;
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) {
        VertexHandle a = c->vertex(i), b = c->vertex(j);
        if (!seen.insert(std::minmax(a->info().serial, b->info().serial)).second) continue;
        edges.emplace_back(a, b);
        const double l = std::sqrt(CGAL::squared_distance(a->point(), b->point()));
        for (VertexHandle v : {a, b}) lengths[v->info().serial].first += l, ++lengths[v->info().serial].second;
      }
  }
  ASSERT_GT(edges.size(), 1000u);
  std::size_t lowered = 0, kept = 0;
  for (VertexHandle v : dt.finite_vertex_handles()) {
    auto it = lengths.find(v->info().serial);
    if (it == lengths.end()) continue;
    const double mean = it->second.first / it->second.second;
    ASSERT_GT(v->info().size, 0);
    EXPECT_LE(v->info().size, mean * (1 + 1e-12));
    (v->info().size < mean * (1 - 1e-9) ? lowered : kept)++;
  }
  EXPECT_GT(lowered, 10u);  // around the cluster
  EXPECT_GT(kept, 10u);
  for (const auto& [a, b] : edges) {
    const double l = std::sqrt(CGAL::squared_distance(a->point(), b->point()));
    EXPECT_LE(a->info().size, b->info().size + kLipschitz * l + 1e-12);
    EXPECT_LE(b->info().size, a->info().size + kLipschitz * l + 1e-12);
  }
}

// The domain's grid answers closest-point and inside queries from short lists
// of candidate faces: they must agree with a search over every face.
TEST(Domain, ClosestPointsAndSidesMatchASearchOverEveryFace) {
  const double R = 2.0, r = 0.6;
  const TriangleMesh surface = triangulate(fixtures::torus(48, 16, R, r));
  const Features features = detect_features(surface, build_adjacency(surface), FeatureOptions{});
  const Domain domain(surface, features);
  std::vector<Kernel::Triangle_3> triangles;
  for (const auto& t : surface.triangles)
    triangles.emplace_back(to_cgal(surface.positions[t[0]]), to_cgal(surface.positions[t[1]]), to_cgal(surface.positions[t[2]]));
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> x(-3.2, 3.2), z(-1.0, 1.0), near(-0.05, 0.05);
  std::uniform_int_distribution<std::size_t> vertex(0, surface.positions.size() - 1);
  std::size_t inside_checked = 0;
  for (int i = 0; i < 3000; ++i) {
    Point3 p = {x(rng), x(rng), z(rng)};
    if (i % 2 == 1) {  // near the surface, where the lists are built and used most
      const Point3& s = surface.positions[vertex(rng)];
      p = {s[0] + near(rng), s[1] + near(rng), s[2] + near(rng)};
    }
    double brute = std::numeric_limits<double>::infinity();
    for (const auto& t : triangles) brute = std::min(brute, std::sqrt(CGAL::squared_distance(to_cgal(p), t)));
    const Point3 c = domain.closest_on_surface(p).point;
    ASSERT_NEAR(std::sqrt(CGAL::squared_distance(to_cgal(p), to_cgal(c))), brute, 1e-9) << "point " << i;
    // Away from the polygon's deviation from the true torus, the side is the torus's.
    const double tube = std::hypot(std::hypot(p[0], p[1]) - R, p[2]) - r;
    if (std::abs(tube) > 0.05) {
      EXPECT_EQ(domain.inside(p), tube < 0) << "point " << i;
      ++inside_checked;
    }
  }
  EXPECT_GT(inside_checked, 1000u);
}

// A move that breaks the Delaunay property but no cell's orientation is made
// by flips; whichever way move_vertex takes, the triangulation must be the
// one CGAL's removal and reinsertion gives (Delaunay triangulations, with
// CGAL's symbolic perturbation, are unique) and a valid Delaunay one.
TEST(MoveVertex, GivesTheTriangulationOfARemovalAndReinsertion) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(0, 1), jitter(-0.35, 0.35);
  Delaunay by_move, by_cgal;
  std::vector<VertexHandle> moved, reference;
  for (int i = 0; i < 600; ++i) {
    const Point3 p{unit(rng), unit(rng), unit(rng)};
    moved.push_back(add(by_move, p, Site::interior));
    reference.push_back(add(by_cgal, p, Site::interior));
  }
  auto cells_by_serial = [](const Delaunay& dt) {
    std::set<std::array<Index, 4>> cells;
    for (CellHandle c : dt.finite_cell_handles()) {
      std::array<Index, 4> key;
      for (int i = 0; i < 4; ++i) key[i] = c->vertex(i)->info().serial;
      std::sort(key.begin(), key.end());
      cells.insert(key);
    }
    return cells;
  };
  int kept_connectivity = 0;
  for (int step = 0; step < 400; ++step) {
    const std::size_t i = std::size_t(unit(rng) * double(moved.size())) % moved.size();
    // A move of about a third of the spacing (600 points in a unit cube: 0.12).
    const Point3 from = to_point(moved[i]->point());
    const Point3 to{from[0] + 0.12 * jitter(rng), from[1] + 0.12 * jitter(rng), from[2] + 0.12 * jitter(rng)};
    bool same_cells = false;
    std::vector<CellHandle> changed;
    ASSERT_TRUE(move_vertex(by_move, moved[i], to, &changed, &same_cells));
    kept_connectivity += same_cells;
    // Every cell the vertex has now changed with it, and none is listed twice.
    std::vector<CellHandle> star;
    by_move.finite_incident_cells(moved[i], std::back_inserter(star));
    for (CellHandle c : star) ASSERT_NE(std::find(changed.begin(), changed.end(), c), changed.end()) << "step " << step;
    std::set<CellHandle> distinct(changed.begin(), changed.end());
    ASSERT_EQ(distinct.size(), changed.size());
    ASSERT_EQ(by_cgal.move_if_no_collision(reference[i], to_cgal(to)), reference[i]);
  }
  EXPECT_TRUE(by_move.is_valid());
  EXPECT_EQ(cells_by_serial(by_move), cells_by_serial(by_cgal));
  EXPECT_LT(kept_connectivity, 400);  // most moves here change it
}

// The initial interior vertices lie on a body-centred cubic lattice whose
// tetrahedra meet the size bound and have dihedral angles of 60 and 90
// degrees, half a spacing clear of the surface; none with a sizing field or
// beside acute creases.
TEST(Initialisation, InteriorStartsOnABodyCentredCubicLattice) {
  const TriangleMesh sphere = triangulate(fixtures::uv_sphere(32, 64, 1.0));
  const Features features = detect_features(sphere, build_adjacency(sphere), FeatureOptions{});
  const Domain domain(sphere, features);
  for (const bool by_radius : {false, true}) {
    SCOPED_TRACE(by_radius);
    ResolvedCriteria criteria;
    criteria.size = 0.15;
    criteria.approximation = 0.01;
    criteria.crease_approximation = 0.01;
    criteria.size_by_radius = by_radius;
    Delaunay dt;
    insert_initial_vertices(dt, domain, criteria);
    // The spacing: the longest BCC edge is the cube's a, the circumradius a √5 / 4.
    const double a = 0.95 * (by_radius ? criteria.size * std::sqrt(6.0 / 5.0) : criteria.size);
    std::size_t interior = 0;
    for (VertexHandle v : dt.finite_vertex_handles()) {
      if (v->info().site != Site::interior) continue;
      ++interior;
      const Point3 p = to_point(v->point());
      EXPECT_TRUE(domain.inside(p));
      EXPECT_GE(norm(sub(domain.closest_on_surface(p).point, p)), 0.5 * a - 1e-9);
      // 2 p / a: integers, all even (cube corners) or all odd (cube centres); the sphere's box is centred at 0.
      std::array<long, 3> twice{};
      for (int k = 0; k < 3; ++k) {
        twice[k] = std::lround(2 * p[k] / a);
        EXPECT_NEAR(2 * p[k] / a, double(twice[k]), 1e-9);
      }
      EXPECT_TRUE((twice[0] - twice[1]) % 2 == 0 && (twice[1] - twice[2]) % 2 == 0) << p[0] << " " << p[1] << " " << p[2];
    }
    // A ball of radius 1 - a/2 at 2 / a³ points per volume, less what the
    // surface's faceting and the lattice's edge cut off.
    const double ball = 4.0 / 3.0 * M_PI * std::pow(1 - 0.5 * a, 3);
    EXPECT_GT(double(interior), 0.6 * ball * 2 / std::pow(a, 3));
    std::size_t lattice_cells = 0;
    for (CellHandle c : dt.finite_cell_handles()) {
      // Cells deep inside the lattice (along its edge, cells join points across the gaps it leaves).
      bool deep = true;
      std::array<Point3, 4> corners;
      for (int i = 0; i < 4; ++i) {
        corners[i] = to_point(c->vertex(i)->point());
        deep = deep && c->vertex(i)->info().site == Site::interior && norm(corners[i]) < 1 - 2.5 * a;
      }
      if (!deep) continue;
      ++lattice_cells;
      const Point3 centre = to_point(CGAL::circumcenter(c->vertex(0)->point(), c->vertex(1)->point(), c->vertex(2)->point(),
                                                        c->vertex(3)->point()));
      double longest = 0;
      for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j) longest = std::max(longest, norm(sub(corners[i], corners[j])));
      if (by_radius) EXPECT_LT(norm(sub(centre, corners[0])), criteria.size * std::sqrt(6.0) / 4);  // the regular tetrahedron's
      else EXPECT_LT(longest, criteria.size);
      const auto [lowest, highest] = dihedral_range(c);
      EXPECT_NEAR(lowest, 60.0, 1e-6);
      EXPECT_NEAR(highest, 90.0, 1e-6);
    }
    EXPECT_GT(lattice_cells, interior);
  }
  // With tubes around acute creases, and with a sizing field: boundary samples only.
  auto interior_vertices = [](const Delaunay& dt) {
    std::size_t n = 0;
    for (VertexHandle v : dt.finite_vertex_handles()) n += v->info().site == Site::interior;
    return n;
  };
  const TriangleMesh wedge = triangulate(fixtures::triangular_prism(45, 2.0));
  const Features wedge_features = detect_features(wedge, build_adjacency(wedge), FeatureOptions{});
  Domain wedge_domain(wedge, wedge_features);
  ResolvedCriteria criteria;
  criteria.size = 0.2;
  criteria.approximation = 0.01;
  criteria.crease_approximation = 0.01;
  Delaunay untubed, tubed, sized;
  insert_initial_vertices(untubed, wedge_domain, criteria);
  EXPECT_GT(interior_vertices(untubed), 0u);
  SizingOptions grading;
  grading.feature_size = 0.05;
  grading.growth = 0.5;
  const SizingField field(criteria.size, grading, wedge_domain);
  ResolvedCriteria graded = criteria;
  graded.sizing = &field;
  insert_initial_vertices(sized, wedge_domain, graded);
  EXPECT_EQ(interior_vertices(sized), 0u);
  wedge_domain.set_crease_tubes(acute_crease_tubes(wedge_domain, criteria));
  ASSERT_TRUE(wedge_domain.has_crease_tubes());
  insert_initial_vertices(tubed, wedge_domain, criteria);
  EXPECT_EQ(interior_vertices(tubed), 0u);
  // A long rod: lattice points along the z axis; none turned along the box's
  // diagonal, where the box holds over 64 times its volume.
  TriangleMesh rod = triangulate(fixtures::triangular_prism(60, 20.0));
  for (const bool turned : {false, true}) {
    SCOPED_TRACE(turned);
    if (turned) {  // z onto (1, 1, 1) / sqrt 3: about the axis z x (1, 1, 1), by acos(1 / sqrt 3)
      const Vector3 axis{-1 / std::sqrt(2.0), 1 / std::sqrt(2.0), 0};
      const double c = 1 / std::sqrt(3.0), s = std::sqrt(2.0 / 3.0);
      for (Point3& p : rod.positions) p = add(add(scale(p, c), scale(cross(axis, p), s)), scale(axis, dot(axis, p) * (1 - c)));
    }
    const Features rod_features = detect_features(rod, build_adjacency(rod), FeatureOptions{});
    const Domain rod_domain(rod, rod_features);
    Delaunay rod_dt;
    insert_initial_vertices(rod_dt, rod_domain, criteria);
    if (turned) EXPECT_EQ(interior_vertices(rod_dt), 0u);
    else EXPECT_GT(interior_vertices(rod_dt), 20u);
  }
}

// Patch samples keep half a size from the creases (beyond the first three of
// a patch, which a thin patch needs wherever they fall): a nearer one can be
// the nearest vertex of a crease point between two crease samples, and the
// topology test then inserts a crease point beside it. Not with tubes around
// acute creases, which keep samples out of the tubes instead.
TEST(Initialisation, PatchSamplesKeepHalfASizeFromCreases) {
  auto samples_near_creases = [](const Domain& domain, const ResolvedCriteria& criteria) {
    Delaunay dt;
    insert_initial_vertices(dt, domain, criteria);
    std::size_t near = 0, surface = 0;
    for (VertexHandle v : dt.finite_vertex_handles()) {
      if (v->info().site != Site::surface) continue;
      ++surface;
      const Point3 p = to_point(v->point());
      const Domain::CreaseHit hit = domain.closest_crease(p);
      near += hit.crease >= 0 && norm(sub(hit.point, p)) < 0.5 * criteria.size;
    }
    return std::pair{near, surface};
  };
  ResolvedCriteria criteria;
  criteria.size = 0.05;
  criteria.approximation = 0.01;
  criteria.crease_approximation = 0.01;
  const TriangleMesh cube = triangulate(fixtures::unit_cube());
  const Features cube_features = detect_features(cube, build_adjacency(cube), FeatureOptions{});
  const Domain cube_domain(cube, cube_features);  // keeps references to both
  ASSERT_FALSE(cube_domain.has_crease_tubes());
  const auto [near, surface] = samples_near_creases(cube_domain, criteria);
  EXPECT_LE(near, 6u * 3u);  // the first three of each face at most
  EXPECT_GT(surface, 6u * 150u);  // one per size² would be 400 a face, less those too near another
  // The 45-degree wedge gets tubes around its apex: its samples may come
  // nearer its other creases (its caps' edges and the two 67.5-degree ones).
  const TriangleMesh wedge = triangulate(fixtures::triangular_prism(45, 2.0));
  const Features wedge_features = detect_features(wedge, build_adjacency(wedge), FeatureOptions{});
  Domain wedge_domain(wedge, wedge_features);
  wedge_domain.set_crease_tubes(acute_crease_tubes(wedge_domain, criteria));
  ASSERT_TRUE(wedge_domain.has_crease_tubes());
  EXPECT_GT(samples_near_creases(wedge_domain, criteria).first, 5u * 3u);
}

// The restricted crease edges come from walking a crease's input segments
// through the Voronoi cells. Two crease samples placed symmetrically around
// one of its input vertices have their dual face exactly there, where one
// segment ends and the next starts: the edge between them must still be
// found, else the disk condition inserts crease points beside every such
// vertex (cube-meshed, whose creases are polylines, got 33).
// A collinear facet has no circumcentre: CGAL divides by zero there (and
// asserts where its assertions are on; the tetmesh fuzzer hit it in an NODT
// move that lined a surface vertex up with two of its neighbours).
TEST(RestrictedDelaunay, ACollinearFacetHasNoCircumcentre) {
  const std::optional<Point3> right = triangle_circumcenter({0, 0, 0}, {2, 0, 0}, {0, 2, 1});
  ASSERT_TRUE(right.has_value());
  for (const Point3& corner : {Point3{0, 0, 0}, Point3{2, 0, 0}, Point3{0, 2, 1}})
    EXPECT_NEAR(norm(sub(*right, corner)), norm(sub(*right, Point3{0, 0, 0})), 1e-12);
  EXPECT_NEAR(dot(sub(*right, Point3{0, 0, 0}), cross(Vector3{2, 0, 0}, Vector3{0, 2, 1})), 0, 1e-12);  // in the plane
  EXPECT_FALSE(triangle_circumcenter({0, 0, 0}, {1, 1, 1}, {3, 3, 3}).has_value());
  EXPECT_FALSE(triangle_circumcenter({0.5, 0.25, 1}, {0.5, 0.25, 1}, {2, 0, 0}).has_value());  // two corners at one point
}

TEST(RestrictedDelaunay, CreaseEdgeAcrossAnInputVertexOfTheCreaseIsFound) {
  std::vector<std::array<int, 3>> cells;
  for (int i = 0; i < 8; ++i) cells.push_back({i & 1, i >> 1 & 1, i >> 2 & 1});
  const TriangleMesh block = triangulate(fixtures::voxel_surface(cells, true));  // [0, 2]³: each cube edge two input edges
  const Features features = detect_features(block, build_adjacency(block), FeatureOptions{});
  ASSERT_EQ(features.creases.size(), 12u);
  const Domain domain(block, features);
  Delaunay dt;
  for (Index v : features.feature_vertices) add(dt, block.positions[v], Site::feature)->info().feature = v;
  for (std::size_t c = 0; c < features.creases.size(); ++c) {
    const std::vector<Index>& polyline = features.creases[c].vertices;
    ASSERT_EQ(polyline.size(), 3u);
    const Point3& middle = block.positions[polyline[1]];
    for (Index end : {polyline[0], polyline[2]})  // a quarter of the way from the middle to each end
      add(dt, varimesh::add(middle, scale(sub(block.positions[end], middle), 0.25)), Site::crease)->info().feature = Index(c);
  }
  const RestrictedDelaunay restricted = restrict_to_domain(dt, domain);
  std::map<Index, int> edges_at;  // by serial
  for (const auto& [key, edge] : restricted.edges)
    for (const VertexHandle& v : key) ++edges_at[v->info().serial];
  std::size_t samples = 0;
  for (VertexHandle v : dt.finite_vertex_handles()) {
    if (v->info().site != Site::crease) continue;
    ++samples;
    EXPECT_EQ(edges_at[v->info().serial], 2) << "crease " << v->info().feature;
  }
  EXPECT_EQ(samples, 24u);
  EXPECT_EQ(restricted.edges.size(), 3u * 12u);  // corner, sample, sample, corner on each crease
}

// The same where a cyclic crease closes: the walk passes its first input
// vertex again at the end, and two samples placed symmetrically around it
// (and around the opposite vertex) must be joined there too.
TEST(RestrictedDelaunay, CreaseEdgeWhereACyclicCreaseClosesIsFound) {
  // A prism over an octagon mirror-symmetric about the x axis: its rims are
  // cyclic creases (90 degrees) from (2, 0); its sides turn by 45 degrees.
  const std::vector<std::array<double, 2>> ring = {{2, 0}, {1.2, 1.6}, {0, 2}, {-1.2, 1.6}, {-2, 0}, {-1.2, -1.6}, {0, -2}, {1.2, -1.6}};
  const Index n = Index(ring.size());
  TriangleMesh prism;
  for (double z : {-1.0, 1.0})
    for (const auto& [x, y] : ring) prism.positions.push_back({x, y, z});
  prism.positions.push_back({0, 0, -1});
  prism.positions.push_back({0, 0, 1});
  for (Index i = 0; i < n; ++i) {
    const Index j = (i + 1) % n;
    prism.triangles.push_back({i, j, n + j});
    prism.triangles.push_back({i, n + j, n + i});
    prism.triangles.push_back({2 * n, j, i});
    prism.triangles.push_back({2 * n + 1, n + i, n + j});
  }
  const Features features = detect_features(prism, build_adjacency(prism), FeatureOptions{});
  ASSERT_EQ(features.creases.size(), 2u);
  const Domain domain(prism, features);
  Delaunay dt;
  for (std::size_t c = 0; c < features.creases.size(); ++c) {
    const Crease& crease = features.creases[c];
    ASSERT_TRUE(crease.cyclic);
    ASSERT_EQ(crease.vertices.size(), std::size_t(n));
    ASSERT_EQ(prism.positions[crease.vertices[0]][0], 2.0);  // the walk starts on the axis of symmetry
    for (Index middle : {Index(0), n / 2}) {  // a quarter of the way to each neighbour
      const Point3& at = prism.positions[crease.vertices[middle]];
      for (Index step : {Index(1), n - 1}) {
        const Point3& towards = prism.positions[crease.vertices[(middle + step) % n]];
        add(dt, varimesh::add(at, scale(sub(towards, at), 0.25)), Site::crease)->info().feature = Index(c);
      }
    }
  }
  const RestrictedDelaunay restricted = restrict_to_domain(dt, domain);
  std::map<Index, int> edges_at;  // by serial
  for (const auto& [key, edge] : restricted.edges)
    for (const VertexHandle& v : key) ++edges_at[v->info().serial];
  for (VertexHandle v : dt.finite_vertex_handles())
    EXPECT_EQ(edges_at[v->info().serial], 2) << "crease " << v->info().feature << " at " << v->point();
  EXPECT_EQ(restricted.edges.size(), 2u * 4u);  // a cycle of four samples on each rim
}

// After the final passes, moves that broke a criterion are undone where they
// did (roll_back_failures): the vertices of each newly failing element go
// back to where the refinement left them, and moves elsewhere stay, as do
// the elements that failed before.
TEST(Rollback, UndoesTheMovesThatBrokeACriterionAndKeepsTheOthers) {
  const TriangleMesh cube = triangulate(fixtures::unit_cube());
  const Features features = detect_features(cube, build_adjacency(cube), FeatureOptions{});
  const Domain domain(cube, features);
  ResolvedCriteria criteria;
  criteria.size = 0.25;
  criteria.approximation = 0.01;
  criteria.crease_approximation = 0.01;
  Delaunay dt;
  insert_initial_vertices(dt, domain, criteria);
  RestrictedDelaunay restricted = restrict_to_domain(dt, domain);
  std::mt19937_64 rng(3);
  for (int batch = 0; batch < 200; ++batch) {
    if (batch > 0) restricted = restrict_to_domain(dt, domain, &restricted);
    if (refine_batch(dt, domain, restricted, criteria, rng).inserted == 0) break;
  }
  restricted = restrict_to_domain(dt, domain, &restricted);
  // Refinement can stall on a few elements (here by a crease): those stay.
  const std::size_t failing_before = find_failures(dt, domain, restricted, criteria).size();
  const PositionSnapshot before = snapshot_positions(dt, domain, restricted, criteria, 15);
  EXPECT_GE(before.failing.size(), failing_before);  // and the slivers

  // A surface vertex of the face z = 0 pushed half a size along it opens
  // facets past the size; an interior vertex far from it moves a little.
  VertexHandle pushed, nudged;
  for (VertexHandle v : dt.finite_vertex_handles()) {
    const Point3 p = to_point(v->point());
    if (v->info().site == Site::surface && std::abs(p[2]) < 1e-12 && std::abs(p[0] - 0.5) < 0.2 && std::abs(p[1] - 0.5) < 0.2)
      pushed = v;
  }
  ASSERT_NE(pushed, VertexHandle());
  const Point3 start = to_point(pushed->point());
  for (VertexHandle v : dt.finite_vertex_handles())
    if (v->info().site == Site::interior && to_point(v->point())[2] > 0.7 &&
        (nudged == VertexHandle() || norm(sub(to_point(v->point()), start)) > norm(sub(to_point(nudged->point()), start))))
      nudged = v;
  ASSERT_NE(nudged, VertexHandle());
  const Point3 nudged_to = add(to_point(nudged->point()), Point3{0.001, 0, 0});
  ASSERT_TRUE(move_vertex(dt, nudged, nudged_to));
  ASSERT_TRUE(move_vertex(dt, pushed, add(start, Point3{start[0] < 0.5 ? 0.125 : -0.125, 0, 0})));
  restricted = restrict_to_domain(dt, domain, &restricted);
  ASSERT_GT(find_failures(dt, domain, restricted, criteria).size(), failing_before);

  EXPECT_GT(roll_back_failures(dt, domain, restricted, criteria, 15, before), 0u);
  EXPECT_EQ(find_failures(dt, domain, restricted, criteria).size(), failing_before);
  EXPECT_EQ(to_point(pushed->point()), start);
  EXPECT_EQ(to_point(nudged->point()), nudged_to);
  EXPECT_TRUE(dt.is_valid());
}
