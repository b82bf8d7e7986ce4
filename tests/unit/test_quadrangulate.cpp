#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "common/error.h"
#include "fixtures/shapes.h"
#include "mesh/convert.h"
#include "quadrangulate/quadrangulate.h"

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

vq::Quadrangulation run(const TriangleMesh& mesh, const vq::SingularityGraphSpec& graph) {
  vq::QuadrangulateOptions options;
  options.graph = graph;
  NullProgress progress;
  return vq::quadrangulate(mesh, options, progress);
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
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
