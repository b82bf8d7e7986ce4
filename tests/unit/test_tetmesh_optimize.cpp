// Natural-ODT on hand-built triangulations (section 2.5.2.8): the update is
// the minimiser of the ODT energy of a vertex's star.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "fixtures/shapes.h"
#include "mesh/adjacency.h"
#include "mesh/convert.h"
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
    if (pass == 0) EXPECT_GT(r.moved, 0u);
    before = after;
  }
}
