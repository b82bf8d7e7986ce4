#include <gtest/gtest.h>

#include <algorithm>

#include "common/error.h"
#include "fixtures/shapes.h"
#include "mesh/validate.h"

namespace varimesh {
namespace {

std::vector<Finding> with_code(const ValidationReport& report, const std::string& code) {
  std::vector<Finding> found;
  std::copy_if(report.findings.begin(), report.findings.end(), std::back_inserter(found),
               [&](const Finding& f) { return f.code == code; });
  return found;
}

InputError error_of(void (*require)(const ValidationReport&), const ValidationReport& report) {
  try {
    require(report);
  } catch (const InputError& e) {
    return e;
  }
  ADD_FAILURE() << "no InputError thrown";
  return InputError("none", "none");
}

TEST(Validate, CleanShapesHaveNoFindings) {
  for (const PolygonMesh& mesh : {fixtures::unit_cube(), fixtures::unit_cube_quads(),
                                  fixtures::uv_sphere(8, 12), fixtures::torus(12, 8),
                                  fixtures::double_torus(), fixtures::cube_with_hole()}) {
    const ValidationReport report = validate(mesh);
    EXPECT_TRUE(report.ok());
    EXPECT_TRUE(report.findings.empty()) << report.findings.front().message;
    EXPECT_NO_THROW(require_no_degenerate_faces(report));
    EXPECT_NO_THROW(require_manifold(report));
    EXPECT_NO_THROW(require_oriented(report));
  }
}

TEST(Validate, RepeatedVertexNamesFaceAndVertex) {
  PolygonMesh mesh = fixtures::unit_cube();
  const Index face[4] = {4, 5, 4, 6};
  mesh.add_face(face, 4);  // face 12
  const ValidationReport report = validate(mesh);
  EXPECT_FALSE(report.ok());
  EXPECT_EQ(report.repeated_vertex_faces, 1u);
  const auto found = with_code(report, "repeated_vertex");
  ASSERT_EQ(found.size(), 1u);
  EXPECT_EQ(found[0].message, "face 12 uses vertex 4 twice");
  EXPECT_EQ(found[0].element, 12);
  EXPECT_EQ(found[0].element_kind, "face");

  const InputError e = error_of(require_no_degenerate_faces, report);
  EXPECT_EQ(e.code(), "degenerate_face");
  EXPECT_EQ(std::string(e.what()), "face 12 uses vertex 4 twice");
  EXPECT_EQ(e.where().element, 12);
  EXPECT_EQ(e.where().element_kind, "face");
}

TEST(Validate, ZeroAndTinyAreaFaces) {
  PolygonMesh mesh = fixtures::unit_cube();
  mesh.positions.push_back({0.5, 0.5, 0.5});         // 8
  mesh.positions.push_back({0.5 + 1e-9, 0.5, 0.5});  // 9
  mesh.positions.push_back({0.5, 0.5 + 1e-9, 0.5});  // 10
  mesh.positions.push_back({2, 0, 0});               // 11
  mesh.positions.push_back({3, 0, 0});               // 12
  mesh.positions.push_back({4, 0, 0});               // 13
  const Index tiny[3] = {8, 9, 10}, collinear[3] = {11, 12, 13};
  mesh.add_face(tiny, 3);       // face 12: area 5e-19, far below 1e-14 * 18
  mesh.add_face(collinear, 3);  // face 13: cross product exactly zero
  const ValidationReport report = validate(mesh);
  EXPECT_FALSE(report.ok());
  EXPECT_EQ(report.zero_area_faces, 2u);
  EXPECT_EQ(report.repeated_vertex_faces, 0u);
  const auto found = with_code(report, "zero_area_face");
  ASSERT_EQ(found.size(), 2u);
  EXPECT_EQ(found[0].element, 12);
  EXPECT_EQ(found[0].message,
            "face 12 has area 5e-19, below 1e-14 times the squared bounding-box diagonal");
  EXPECT_EQ(found[1].message, "face 13 has zero area");
  EXPECT_EQ(error_of(require_no_degenerate_faces, report).where().element, 12);
}

TEST(Validate, NonManifoldEdgeListsItsFaces) {
  const ValidationReport report = validate(fixtures::non_manifold_fan());
  EXPECT_FALSE(report.ok());
  EXPECT_EQ(report.non_manifold_edges, 1u);
  EXPECT_EQ(report.non_manifold_vertices, 0u);  // judged by their edge
  EXPECT_EQ(report.orientation_conflicts, 0u);  // only two-face edges have an orientation
  const auto found = with_code(report, "non_manifold_edge");
  ASSERT_EQ(found.size(), 1u);
  EXPECT_EQ(found[0].message, "edge (0, 1) is shared by 3 faces (faces 0, 1, 2)");
  EXPECT_EQ(found[0].element_kind, "edge");
  EXPECT_EQ(found[0].element, 0);

  const InputError e = error_of(require_manifold, report);
  EXPECT_EQ(e.code(), "non_manifold");
  EXPECT_EQ(std::string(e.what()), found[0].message);
  EXPECT_EQ(e.where().element_kind, "edge");
}

TEST(Validate, NonManifoldVertexBetweenTwoCubes) {
  const PolygonMesh mesh = fixtures::cubes_touching_at_vertex();
  const ValidationReport report = validate(mesh);
  EXPECT_EQ(report.non_manifold_edges, 0u);
  EXPECT_EQ(report.non_manifold_vertices, 1u);
  const auto found = with_code(report, "non_manifold_vertex");
  ASSERT_EQ(found.size(), 1u);
  const Point3& p = mesh.positions[std::size_t(found[0].element)];
  EXPECT_EQ(p, (Point3{1, 1, 1}));
  EXPECT_EQ(found[0].message,
            "vertex " + std::to_string(found[0].element) + " joins 2 separate fans of faces");
  const InputError e = error_of(require_manifold, report);
  EXPECT_EQ(e.where().element, found[0].element);
  EXPECT_EQ(e.where().element_kind, "vertex");
  EXPECT_NO_THROW(require_oriented(report));
}

TEST(Validate, FlippedFaceNamesBothFaces) {
  const ValidationReport report = validate(fixtures::cube_with_flipped_face());
  EXPECT_FALSE(report.ok());
  EXPECT_EQ(report.orientation_conflicts, 3u);  // every edge of the flipped triangle
  const auto found = with_code(report, "inconsistent_orientation");
  ASSERT_EQ(found.size(), 3u);
  for (const Finding& f : found) {
    EXPECT_EQ(f.element, 0);
    EXPECT_EQ(f.message.rfind("faces 0 and ", 0), 0u) << f.message;
    EXPECT_NE(f.message.find(" disagree on orientation along edge ("), std::string::npos);
  }
  const InputError e = error_of(require_oriented, report);
  EXPECT_EQ(e.code(), "inconsistent_orientation");
  EXPECT_EQ(std::string(e.what()), found[0].message);
  EXPECT_NO_THROW(require_manifold(report));
}

TEST(Validate, OrientationMessageFormat) {
  // Two triangles on edge (2, 7), both running 2 -> 7.
  PolygonMesh mesh;
  mesh.positions.resize(8, {0, 0, 0});
  mesh.positions[2] = {0, 0, 0};
  mesh.positions[7] = {1, 0, 0};
  mesh.positions[0] = {0, 1, 0};
  mesh.positions[1] = {0, -1, 0};
  const Index a[3] = {2, 7, 0}, b[3] = {2, 7, 1};
  mesh.add_face(a, 3);
  mesh.add_face(b, 3);
  const ValidationReport report = validate(mesh);
  const auto found = with_code(report, "inconsistent_orientation");
  ASSERT_EQ(found.size(), 1u);
  EXPECT_EQ(found[0].message, "faces 0 and 1 disagree on orientation along edge (2, 7)");
}

TEST(Validate, UnusedVerticesAreCountedButAllowed) {
  PolygonMesh mesh = fixtures::unit_cube();
  mesh.positions.push_back({5, 5, 5});
  mesh.positions.push_back({6, 6, 6});
  const ValidationReport report = validate(mesh);
  EXPECT_TRUE(report.ok());
  EXPECT_EQ(report.unused_vertices, 2u);
  const auto found = with_code(report, "unused_vertex");
  ASSERT_EQ(found.size(), 2u);
  EXPECT_EQ(found[0].element, 8);
  EXPECT_EQ(found[1].element, 9);
}

TEST(Validate, PointSetHasNoFindings) {
  PolygonMesh points;
  points.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  const ValidationReport report = validate(points);
  EXPECT_TRUE(report.ok());
  EXPECT_EQ(report.unused_vertices, 0u);
  EXPECT_TRUE(report.findings.empty());
}

TEST(Validate, FindingsAreCappedPerCodeButCountsAreNot) {
  PolygonMesh mesh = fixtures::unit_cube();
  for (int i = 0; i < 30; ++i) mesh.positions.push_back({double(i), 9, 9});
  for (int i = 0; i < 30; ++i) {
    const Index face[3] = {0, 0, 1};
    mesh.add_face(face, 3);
  }
  const ValidationReport report = validate(mesh, 5);
  EXPECT_EQ(report.unused_vertices, 30u);
  EXPECT_EQ(report.repeated_vertex_faces, 30u);
  EXPECT_EQ(with_code(report, "unused_vertex").size(), 5u);
  const auto repeated = with_code(report, "repeated_vertex");
  ASSERT_EQ(repeated.size(), 5u);
  EXPECT_EQ(repeated[0].element, 12);  // element order
  EXPECT_EQ(repeated[4].element, 16);

  const ValidationReport none = validate(mesh, 0);
  EXPECT_TRUE(none.findings.empty());
  EXPECT_EQ(error_of(require_no_degenerate_faces, none).code(), "degenerate_face");
}

TEST(Validate, OutOfRangeIndexIsAnInputError) {
  PolygonMesh mesh = fixtures::unit_cube();
  const Index face[3] = {0, 1, 42};
  mesh.add_face(face, 3);
  try {
    validate(mesh);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "index_out_of_range");
    EXPECT_EQ(e.where().element, 12);
  }
}

}  // namespace
}  // namespace varimesh
