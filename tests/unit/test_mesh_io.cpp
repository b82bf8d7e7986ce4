// Geometry readers and writers: round trips, PLY encodings, sniffing, error
// reporting, limits, and the shared public models when they are present.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <random>
#include <sstream>
#include <string>

#include "common/error.h"
#include "mesh/convert.h"
#include "common/progress.h"
#include "fixtures/shapes.h"
#include "mesh/io.h"

namespace varimesh {
namespace {

// ---------------------------------------------------------------- helpers

// Two quads and a triangle sharing edges, with coordinates that need all 17
// significant digits to survive a text round trip.
PolygonMesh polygon_mesh() {
  PolygonMesh m;
  m.positions = {{0.1, 1.0 / 3.0, -2.5e-7}, {1.0000000000000002, 0, 0}, {1, 1, 1e-300},
                 {0, 1, 12345.678901234567}, {2, 0.5, -0.0}, {-1e10, 3, 7}};
  const Index quad0[] = {0, 1, 2, 3};
  const Index quad1[] = {1, 4, 5, 2};
  const Index tri[] = {0, 3, 5};
  m.add_face(quad0, 4);
  m.add_face(quad1, 4);
  m.add_face(tri, 3);
  return m;
}

PolygonMesh with_normals(PolygonMesh m) {
  for (std::size_t v = 0; v < m.vertex_count(); ++v)
    m.vertex_normals.push_back({0.6, 0.8 * double(v) / 7.0, -1.0 / double(v + 3)});
  return m;
}

PolygonMesh with_labels(PolygonMesh m) {
  for (std::size_t v = 0; v < m.vertex_count(); ++v) m.vertex_labels.push_back(Index(v) * 3 - 4);
  for (std::size_t f = 0; f < m.face_count(); ++f) m.face_labels.push_back(Index(f) + 100);
  return m;
}

// Coordinates a float holds exactly, for binary STL.
PolygonMesh float_exact_mesh() {
  PolygonMesh m;
  m.positions = {{0, 0, 0}, {1.5, 0, 0}, {1.5, 2.25, 0}, {0, 2.25, -0.125}};
  const Index quad[] = {0, 1, 2, 3};
  m.add_face(quad, 4);
  return m;
}

// One positively oriented tet (0,1,2,3) plus a second sharing facet (1,2,3).
TetMesh two_tets() {
  TetMesh t;
  t.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}};
  t.tets = {{0, 1, 2, 3}, {1, 4, 2, 3}};
  t.tet_labels = {1, 2};
  return t;
}

Geometry surface_geometry(PolygonMesh m) {
  Geometry g;
  g.surface = std::move(m);
  return g;
}

Geometry volume_geometry(TetMesh t) {
  Geometry g;
  g.surface = boundary_surface(t);
  g.volume = std::move(t);
  return g;
}

Geometry round_trip(const Geometry& g, Format format, bool ascii = false) {
  WriteOptions options;
  options.ascii = ascii;
  const std::string bytes = write_geometry(g, format, options);
  EXPECT_EQ(sniff_format(bytes), format) << format_name(format);
  return read_geometry(bytes, Format::Auto);
}

std::vector<std::vector<Index>> faces_of(const PolygonMesh& m) {
  std::vector<std::vector<Index>> faces;
  for (std::size_t f = 0; f < m.face_count(); ++f) faces.emplace_back(m.face(f), m.face(f) + m.degree(f));
  return faces;
}

void expect_same_bits(const std::vector<Point3>& a, const std::vector<Point3>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i)
    for (int k = 0; k < 3; ++k)
      EXPECT_EQ(a[i][k] + 0.0, b[i][k] + 0.0) << "point " << i << " component " << k;
}

struct ErrorExpectation {
  std::string code;
  std::vector<std::string> substrings;
};

// Reads and returns the InputError, checking its code and message substrings.
InputError read_error(std::string_view bytes, Format format, const ErrorExpectation& expected,
                      const ReadOptions& options = {}) {
  try {
    read_geometry(bytes, format, options);
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), expected.code) << e.what();
    for (const std::string& s : expected.substrings)
      EXPECT_NE(std::string(e.what()).find(s), std::string::npos)
          << "message '" << e.what() << "' lacks '" << s << "'";
    return e;
  }
  ADD_FAILURE() << "no InputError for code " << expected.code;
  return InputError("none", "none");
}

// Appends scalars in a chosen byte order, for hand-made binary files.
struct Bytes {
  std::string data;
  bool big_endian = false;

  template <class T>
  Bytes& put(T value) {
    char raw[sizeof(T)];
    std::memcpy(raw, &value, sizeof(T));
    if (big_endian != (std::endian::native == std::endian::big)) std::reverse(raw, raw + sizeof(T));
    data.append(raw, sizeof(T));
    return *this;
  }
};

// ---------------------------------------------------------------- names

TEST(FormatNames, RoundTripAndUnknown) {
  for (Format f : {Format::Off, Format::Obj, Format::Ply, Format::Stl, Format::Xyz, Format::Pwn,
                   Format::Draco, Format::Medit, Format::Vtu, Format::Msh})
    EXPECT_EQ(format_from_name(format_name(f)), f);
  EXPECT_EQ(format_name(Format::Medit), "mesh");
  EXPECT_EQ(format_name(Format::Draco), "drc");
  EXPECT_FALSE(format_from_name("gltf").has_value());
  EXPECT_FALSE(format_from_name("").has_value());
}

// ---------------------------------------------------------------- round trips

TEST(RoundTrip, OffPolygonsExactPositions) {
  const PolygonMesh m = polygon_mesh();
  const Geometry g = round_trip(surface_geometry(m), Format::Off);
  EXPECT_EQ(g.source_format, Format::Off);
  expect_same_bits(g.surface.positions, m.positions);
  EXPECT_EQ(faces_of(g.surface), faces_of(m));
  EXPECT_TRUE(g.surface.vertex_normals.empty());
}

TEST(RoundTrip, OffWithNormalsUsesNoff) {
  const PolygonMesh m = with_normals(polygon_mesh());
  const std::string bytes = write_geometry(surface_geometry(m), Format::Off);
  EXPECT_TRUE(bytes.starts_with("NOFF\n"));
  const Geometry g = read_geometry(bytes);
  expect_same_bits(g.surface.vertex_normals, m.vertex_normals);
}

TEST(RoundTrip, ObjWithAndWithoutNormals) {
  for (const PolygonMesh& m : {polygon_mesh(), with_normals(polygon_mesh())}) {
    const Geometry g = round_trip(surface_geometry(m), Format::Obj);
    expect_same_bits(g.surface.positions, m.positions);
    EXPECT_EQ(faces_of(g.surface), faces_of(m));
    expect_same_bits(g.surface.vertex_normals, m.vertex_normals);
  }
}

TEST(RoundTrip, PlyBinaryAndAsciiKeepNormalsAndLabels) {
  const PolygonMesh m = with_labels(with_normals(polygon_mesh()));
  for (bool ascii : {false, true}) {
    SCOPED_TRACE(ascii ? "ascii" : "binary");
    WriteOptions options;
    options.ascii = ascii;
    const std::string bytes = write_geometry(surface_geometry(m), Format::Ply, options);
    EXPECT_NE(bytes.find(ascii ? "format ascii 1.0" : "format binary_little_endian 1.0"),
              std::string::npos);
    const Geometry g = read_geometry(bytes);
    expect_same_bits(g.surface.positions, m.positions);
    expect_same_bits(g.surface.vertex_normals, m.vertex_normals);
    EXPECT_EQ(faces_of(g.surface), faces_of(m));
    EXPECT_EQ(g.surface.vertex_labels, m.vertex_labels);
    EXPECT_EQ(g.surface.face_labels, m.face_labels);
  }
}

TEST(RoundTrip, PlyPointSetAndWideFaces) {
  PolygonMesh points = with_normals(polygon_mesh());
  points.face_start = {0};
  points.face_vertices.clear();
  const Geometry g = round_trip(surface_geometry(points), Format::Ply);
  EXPECT_TRUE(g.is_point_set());
  expect_same_bits(g.surface.vertex_normals, points.vertex_normals);

  // A face of degree 300 needs a list count wider than uchar.
  PolygonMesh ring;
  std::vector<Index> ids;
  for (int i = 0; i < 300; ++i) {
    ring.positions.push_back({std::cos(i * 0.02), std::sin(i * 0.02), 0});
    ids.push_back(Index(i));
  }
  ring.add_face(ids.data(), ids.size());
  EXPECT_EQ(faces_of(round_trip(surface_geometry(ring), Format::Ply).surface), faces_of(ring));
}

TEST(RoundTrip, StlBinaryTriangulatesAndWelds) {
  const PolygonMesh m = float_exact_mesh();
  const std::string bytes = write_geometry(surface_geometry(m), Format::Stl);
  EXPECT_EQ(bytes.size(), 84u + 2u * 50u);
  EXPECT_FALSE(bytes.starts_with("solid"));
  const Geometry g = read_geometry(bytes);
  EXPECT_EQ(g.source_format, Format::Stl);
  expect_same_bits(g.surface.positions, m.positions);  // welded back to 4 vertices
  EXPECT_EQ(faces_of(g.surface), (std::vector<std::vector<Index>>{{0, 1, 2}, {0, 2, 3}}));
}

TEST(RoundTrip, StlAsciiKeepsDoublePrecision) {
  const PolygonMesh m = polygon_mesh();
  const Geometry g = round_trip(surface_geometry(m), Format::Stl, true);
  expect_same_bits(g.surface.positions, m.positions);
  EXPECT_EQ(g.surface.face_count(), 5u);  // 2 quads -> 4 triangles, plus 1
  EXPECT_EQ(triangulate(g.surface).face_count(), 5u);
}

TEST(RoundTrip, XyzAndPwnPointSets) {
  const PolygonMesh m = with_normals(polygon_mesh());
  const Geometry xyz = round_trip(surface_geometry(m), Format::Xyz);
  EXPECT_TRUE(xyz.is_point_set());
  expect_same_bits(xyz.surface.positions, m.positions);
  EXPECT_TRUE(xyz.surface.vertex_normals.empty());

  const Geometry pwn = round_trip(surface_geometry(m), Format::Pwn);
  expect_same_bits(pwn.surface.positions, m.positions);
  expect_same_bits(pwn.surface.vertex_normals, m.vertex_normals);
}

TEST(RoundTrip, MeditTetsLabelsFacetsAndEdges) {
  TetMesh t = two_tets();
  t.boundary_facets = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}};
  t.facet_tags = {7, 8, 9};
  t.feature_edges = {{0, 1}, {1, 4}};
  t.edge_tags = {3, 4};
  t.positions[4] = {1.0 / 3.0, 1e-17, 2.000000000000001};
  const Geometry g = round_trip(volume_geometry(t), Format::Medit);
  ASSERT_TRUE(g.is_volume());
  const TetMesh& r = *g.volume;
  expect_same_bits(r.positions, t.positions);
  EXPECT_EQ(r.tets, t.tets);
  EXPECT_EQ(r.tet_labels, t.tet_labels);
  EXPECT_EQ(r.boundary_facets, t.boundary_facets);
  EXPECT_EQ(r.facet_tags, t.facet_tags);
  EXPECT_EQ(r.feature_edges, t.feature_edges);
  EXPECT_EQ(r.edge_tags, t.edge_tags);
  EXPECT_EQ(g.surface.face_count(), 3u);  // surface = the stored boundary facets
  EXPECT_EQ(g.surface.face_labels, t.facet_tags);
}

TEST(RoundTrip, MeditWithoutTetsIsASurface) {
  const std::string text =
      "MeshVersionFormatted 2\nDimension\n3\n# comment\nVertices 3\n0 0 0 1\n1 0 0 1\n0 1 0 1\n"
      "Triangles\n1\n1 2 3 5\nCorners 1 2\nEnd\n";
  const Geometry g = read_geometry(text);
  EXPECT_EQ(g.source_format, Format::Medit);
  EXPECT_FALSE(g.is_volume());
  EXPECT_EQ(faces_of(g.surface), (std::vector<std::vector<Index>>{{0, 1, 2}}));
  EXPECT_EQ(g.surface.face_labels, std::vector<Index>{5});
}

TEST(RoundTrip, DracoDispatch) {
  const PolygonMesh m = polygon_mesh();
  const std::string bytes = write_geometry(surface_geometry(m), Format::Draco);
  ASSERT_EQ(sniff_format(bytes), Format::Draco);
  const Geometry g = read_geometry(bytes);
  EXPECT_EQ(g.source_format, Format::Draco);
  EXPECT_EQ(g.surface.face_count(), 5u);  // fan-triangulated by the codec
}

// ---------------------------------------------------------------- tet writers

TEST(TetWriters, VtuHasPointsCellsAndLabels) {
  const std::string vtu = write_geometry(volume_geometry(two_tets()), Format::Vtu);
  EXPECT_EQ(sniff_format(vtu), Format::Vtu);
  // Two tetrahedra and their six (computed, untagged) boundary facets.
  for (const char* s : {"<VTKFile type=\"UnstructuredGrid\"", "NumberOfPoints=\"5\"", "NumberOfCells=\"8\"",
                        "Name=\"connectivity\"", "0 1 2 3\n1 4 2 3\n", "Name=\"offsets\"", "4\n8\n11\n14\n",
                        "Name=\"types\"", "10\n10\n5\n5\n5\n5\n5\n5\n        </", "Name=\"dimension\"", "3\n3\n2\n",
                        "Name=\"label\"", "1\n2\n-1\n-1\n-1\n-1\n-1\n-1\n        </", "</VTKFile>"})
    EXPECT_NE(vtu.find(s), std::string::npos) << s;
}

// tetmesh's output carries its boundary facets by patch and its crease edges
// by crease: both volume formats with cells of their own keep them.
TEST(TetWriters, VtuAndMshKeepPatchesAndCreases) {
  TetMesh t = two_tets();
  t.boundary_facets = {{0, 2, 1}, {0, 1, 3}};
  t.facet_tags = {5, 6};
  t.feature_edges = {{0, 1}, {1, 2}, {2, 0}};
  t.edge_tags = {3, 3, 4};
  const std::string vtu = write_geometry(volume_geometry(t), Format::Vtu);
  for (const char* s : {"NumberOfCells=\"7\"", "0 1 2 3\n1 4 2 3\n0 2 1\n0 1 3\n0 1\n1 2\n2 0\n        </",
                        "4\n8\n11\n14\n16\n18\n20\n        </", "10\n10\n5\n5\n3\n3\n3\n        </", "3\n3\n2\n2\n1\n1\n1\n        </",
                        "1\n2\n5\n6\n3\n3\n4\n        </"})
    EXPECT_NE(vtu.find(s), std::string::npos) << s << "\n" << vtu;
  const std::string msh = write_geometry(volume_geometry(t), Format::Msh);
  for (const char* s : {"1 1 \"crease_3\"\n1 2 \"crease_4\"\n2 1 \"patch_5\"", "$Entities\n0 2 2 2\n",
                        // 3 edges (two curves), 2 facets, 2 tets in six blocks; the lines first, numbered from 1.
                        "$Elements\n6 7 1 7\n1 1 1 2\n1 1 2\n2 2 3\n1 2 1 1\n3 3 1\n2 1 2 1\n4 1 3 2\n"})
    EXPECT_NE(msh.find(s), std::string::npos) << s << "\n" << msh;
}

TEST(TetWriters, MshHasEntitiesNodesAndTaggedBoundary) {
  TetMesh t = two_tets();
  const std::string msh = write_geometry(volume_geometry(t), Format::Msh);
  EXPECT_EQ(sniff_format(msh), Format::Msh);
  for (const char* s : {"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n", "\"subdomain_1\"", "\"subdomain_2\"",
                        "\"patch_0\"", "$Nodes\n1 5 1 5\n3 1 0 5\n", "$Elements\n", "$EndElements\n"})
    EXPECT_NE(msh.find(s), std::string::npos) << s;
  // 6 boundary triangles (untagged: one patch) in one block, 2 tets in two blocks.
  EXPECT_NE(msh.find("$Elements\n3 8 1 8\n2 1 2 6\n"), std::string::npos) << msh;
  EXPECT_NE(msh.find("3 1 4 1\n7 1 2 3 4\n3 2 4 1\n8 2 5 3 4\n"), std::string::npos) << msh;

  t.boundary_facets = {{0, 2, 1}, {0, 1, 3}};
  t.facet_tags = {5, 6};
  const std::string tagged = write_geometry(volume_geometry(t), Format::Msh);
  EXPECT_NE(tagged.find("\"patch_5\""), std::string::npos);
  EXPECT_NE(tagged.find("\"patch_6\""), std::string::npos);
  EXPECT_NE(tagged.find("2 1 2 1\n1 1 3 2\n2 2 2 1\n2 1 2 4\n"), std::string::npos) << tagged;
}

TEST(TetWriters, SurfaceFormatsWriteTheBoundary) {
  const Geometry g = read_geometry(write_geometry(volume_geometry(two_tets()), Format::Off));
  EXPECT_EQ(g.surface.vertex_count(), 5u);
  EXPECT_EQ(g.surface.face_count(), 6u);
}

TEST(TetWriters, UnsupportedCombinations) {
  PolygonMesh points = polygon_mesh();
  points.face_start = {0};
  points.face_vertices.clear();
  for (auto [geometry, format] : {std::pair{surface_geometry(points), Format::Stl},
                                  std::pair{surface_geometry(polygon_mesh()), Format::Medit},
                                  std::pair{surface_geometry(polygon_mesh()), Format::Vtu},
                                  std::pair{surface_geometry(points), Format::Msh},
                                  std::pair{surface_geometry(polygon_mesh()), Format::Pwn}}) {
    try {
      write_geometry(geometry, format);
      ADD_FAILURE() << "no error for " << format_name(format);
    } catch (const InputError& e) {
      EXPECT_EQ(e.code(), "format_unsupported") << format_name(format);
    }
  }
  read_error("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\">", Format::Auto,
             {"format_unsupported", {"vtu"}});
}

// ---------------------------------------------------------------- conversions

double enclosed_volume(const PolygonMesh& m) {
  double six_v = 0;
  for (std::size_t f = 0; f < m.face_count(); ++f) {
    const Point3& a = m.positions[std::size_t(m.face(f)[0])];
    const Point3& b = m.positions[std::size_t(m.face(f)[1])];
    const Point3& c = m.positions[std::size_t(m.face(f)[2])];
    six_v += a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
             a[2] * (b[0] * c[1] - b[1] * c[0]);
  }
  return six_v / 6;
}

TEST(Convert, ComputedBoundaryIsOutwardEvenForInvertedTets) {
  TetMesh t = two_tets();
  const PolygonMesh b = boundary_surface(t);
  EXPECT_EQ(b.face_count(), 6u);  // the shared facet is interior
  EXPECT_TRUE(b.face_labels.empty());
  EXPECT_NEAR(enclosed_volume(b), 1.0 / 6 + 1.0 / 3, 1e-12);

  std::swap(t.tets[1][0], t.tets[1][1]);  // negatively oriented
  EXPECT_NEAR(enclosed_volume(boundary_surface(t)), 1.0 / 6 + 1.0 / 3, 1e-12);
}

TEST(Convert, BoundarySurfaceCompactsVertices) {
  TetMesh t = two_tets();
  t.positions.push_back({9, 9, 9});  // unused
  t.boundary_facets = {{4, 2, 3}};
  t.facet_tags = {11};
  const PolygonMesh b = boundary_surface(t);
  EXPECT_EQ(b.vertex_count(), 3u);
  EXPECT_EQ(faces_of(b), (std::vector<std::vector<Index>>{{2, 0, 1}}));
  EXPECT_EQ(b.face_labels, std::vector<Index>{11});
  EXPECT_EQ(boundary_facets(t).facets, t.boundary_facets);
}

TEST(Convert, TriangulateKeepsLabelsAndBack) {
  const PolygonMesh m = with_labels(polygon_mesh());
  const TriangleMesh t = triangulate(m);
  ASSERT_EQ(t.face_count(), 5u);
  EXPECT_EQ(t.triangles[1], (std::array<Index, 3>{0, 2, 3}));
  EXPECT_EQ(t.face_labels, (std::vector<Index>{100, 100, 101, 101, 102}));
  const PolygonMesh back = to_polygon_mesh(t);
  EXPECT_EQ(back.face_count(), 5u);
  EXPECT_EQ(back.face_labels, t.face_labels);

  const PointSet p = to_point_set(with_normals(m));
  EXPECT_EQ(p.size(), m.vertex_count());
  EXPECT_TRUE(p.has_normals());
  EXPECT_EQ(to_polygon_mesh(p).vertex_normals, p.normals);
}

// ---------------------------------------------------------------- PLY encodings

// x y z as float, a double "confidence", uchar/uint list, face label, and an
// unknown element with a list property: all in big-endian byte order.
std::string big_endian_ply() {
  Bytes b{"ply\nformat binary_big_endian 1.0\ncomment hand made\n"
          "element vertex 3\nproperty float x\nproperty double confidence\nproperty float y\n"
          "property float z\nproperty short label\n"
          "element range_grid 2\nproperty list uchar int vertex_indices\n"
          "element face 1\nproperty list uchar uint vertex_index\nproperty uchar label\n"
          "end_header\n",
          true};
  const float xyz[3][3] = {{0.5f, 1, 2}, {-3, 4.25f, 5}, {6, 7, -8.5f}};
  for (int v = 0; v < 3; ++v)
    b.put(xyz[v][0]).put(0.75).put(xyz[v][1]).put(xyz[v][2]).put(std::int16_t(-v));
  b.put(std::uint8_t(0));                                      // empty range_grid cell
  b.put(std::uint8_t(2)).put(std::int32_t(9)).put(std::int32_t(10));  // a cell with two entries
  b.put(std::uint8_t(3)).put(std::uint32_t(2)).put(std::uint32_t(0)).put(std::uint32_t(1));
  b.put(std::uint8_t(42));
  return b.data;
}

TEST(Ply, ReadsBigEndianWithSkippedPropertiesAndElements) {
  const Geometry g = read_geometry(big_endian_ply());
  const PolygonMesh& m = g.surface;
  expect_same_bits(m.positions, {{0.5, 1, 2}, {-3, 4.25, 5}, {6, 7, -8.5}});
  EXPECT_EQ(faces_of(m), (std::vector<std::vector<Index>>{{2, 0, 1}}));
  EXPECT_EQ(m.vertex_labels, (std::vector<Index>{0, -1, -2}));
  EXPECT_EQ(m.face_labels, std::vector<Index>{42});
}

TEST(Ply, ReadsLittleEndianDoublesAndUshortIndices) {
  Bytes b{"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\n"
          "property double y\nproperty double z\nproperty double nx\nproperty double ny\n"
          "property double nz\nelement face 1\nproperty list uchar ushort vertex_indices\nend_header\n",
          false};
  for (int v = 0; v < 3; ++v) b.put(0.1 * v).put(0.2).put(1.0 / 3).put(0.0).put(0.0).put(1.0);
  b.put(std::uint8_t(3)).put(std::uint16_t(0)).put(std::uint16_t(1)).put(std::uint16_t(2));
  const Geometry g = read_geometry(b.data);
  EXPECT_EQ(g.surface.positions[2], (Point3{0.1 * 2, 0.2, 1.0 / 3}));
  EXPECT_EQ(g.surface.vertex_normals.size(), 3u);
  EXPECT_EQ(faces_of(g.surface), (std::vector<std::vector<Index>>{{0, 1, 2}}));
}

TEST(Ply, ReadsAsciiWithExtraPropertiesAndRangeGrid) {
  const std::string text =
      "ply\r\nformat ascii 1.0\r\nobj_info a scanner\r\nelement vertex 4\r\nproperty float x\r\n"
      "property float y\r\nproperty float z\r\nproperty float confidence\r\nproperty uchar red\r\n"
      "element range_grid 3\r\nproperty list uchar int vertex_indices\r\n"
      "element face 2\r\nproperty list uchar int vertex_indices\r\nend_header\r\n"
      "0 0 0 0.5 255 \r\n1 0 0 0.5 1\r\n1 1 0 0.1 2\r\n0 1 0 1 3\r\n"
      "0\r\n1 3\r\n2 0 1\r\n"
      "3 0 1 2\r\n3 0 2 3\r\n";
  const Geometry g = read_geometry(text);
  EXPECT_EQ(g.surface.vertex_count(), 4u);
  EXPECT_EQ(faces_of(g.surface), (std::vector<std::vector<Index>>{{0, 1, 2}, {0, 2, 3}}));
  EXPECT_TRUE(g.surface.vertex_labels.empty());
}

// ---------------------------------------------------------------- sniffing

TEST(Sniff, EveryFormat) {
  EXPECT_EQ(sniff_format("ply\nformat ascii 1.0\n"), Format::Ply);
  EXPECT_EQ(sniff_format("OFF\n3 1 0\n"), Format::Off);
  EXPECT_EQ(sniff_format("# made by hand\nCOFF 3 1 0\n"), Format::Off);
  EXPECT_EQ(sniff_format("NOFF\n"), Format::Off);
  EXPECT_EQ(sniff_format("DRACO\x02\x02"), Format::Draco);
  EXPECT_EQ(sniff_format("MeshVersionFormatted 2\nDimension 3\n"), Format::Medit);
  EXPECT_EQ(sniff_format("solid cube\n facet normal 0 0 1\n"), Format::Stl);
  EXPECT_EQ(sniff_format("v 1 2 3\n"), Format::Obj);
  EXPECT_EQ(sniff_format("# Blender\nmtllib a.mtl\no Cube\n"), Format::Obj);
  EXPECT_EQ(sniff_format("g group\nf 1 2 3\n"), Format::Obj);
  EXPECT_EQ(sniff_format("# only a comment\n"), Format::Obj);
  EXPECT_EQ(sniff_format("1 2 3\n4 5 6\n"), Format::Xyz);
  EXPECT_EQ(sniff_format("# points\n1 2 3 0 0 1\n"), Format::Pwn);
  EXPECT_EQ(sniff_format("$MeshFormat\n4.1 0 8\n"), Format::Msh);
  EXPECT_EQ(sniff_format(write_geometry(surface_geometry(float_exact_mesh()), Format::Stl)), Format::Stl);
}

TEST(Sniff, BinaryStlWhoseHeaderSaysSolid) {
  std::string bytes = write_geometry(surface_geometry(float_exact_mesh()), Format::Stl);
  bytes.replace(0, 11, "solid facet");  // some exporters write exactly this
  EXPECT_EQ(sniff_format(bytes), Format::Stl);
  const Geometry g = read_geometry(bytes);
  EXPECT_EQ(g.surface.vertex_count(), 4u);
  EXPECT_EQ(g.surface.face_count(), 2u);
}

TEST(Sniff, UnknownContent) {
  for (std::string_view bytes : {std::string_view(""), std::string_view("\n\n  \n"),
                                 std::string_view("hello world\n"), std::string_view("1 2\n"),
                                 std::string_view("\x01\x02\x03garbage", 10)}) {
    try {
      sniff_format(bytes);
      ADD_FAILURE() << "sniffed " << bytes;
    } catch (const InputError& e) {
      EXPECT_EQ(e.code(), "unknown_format");
    }
  }
}

// ---------------------------------------------------------------- OFF / OBJ details

TEST(Off, HeaderVariantsCommentsAndColors) {
  const std::string text =
      "# comment before\nCOFF 4 2 5 # counts on the header line\n"
      "0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n\n1 1 0 0 0 255 255\n0 1 0 1 1 1 1\n"
      "3 0 1 2 0.5 0.5 0.5\n3   0 2 3 # a comment\n";
  const Geometry g = read_geometry(text);
  EXPECT_EQ(g.surface.vertex_count(), 4u);
  EXPECT_EQ(faces_of(g.surface), (std::vector<std::vector<Index>>{{0, 1, 2}, {0, 2, 3}}));
}

TEST(Obj, FaceFormsNegativeIndicesAndNormals) {
  const std::string text =
      "# test\nmtllib x.mtl\no thing\nv 0 0 0\nv 1 0 0\nv 1 1 0 1.0\nv 0 1 0 0.5 0.5 0.5\n"
      "vt 0 0\nvt 1 0\nvn 0 0 1\nvn 0 0 1\ns off\nusemtl m\n"
      "f 1//1 2//1 3//2\nf -4/1/1 3/2/2 -1//1\n";
  const Geometry g = read_geometry(text);
  EXPECT_EQ(faces_of(g.surface), (std::vector<std::vector<Index>>{{0, 1, 2}, {0, 2, 3}}));
  // vertex 2 gets normals 1 and 2, which are equal: kept.
  ASSERT_EQ(g.surface.vertex_normals.size(), 4u);
  EXPECT_EQ(g.surface.vertex_normals[2], (Vector3{0, 0, 1}));

  const Geometry plain = read_geometry("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/2 3/3\nf 1 2 3\n");
  EXPECT_EQ(plain.surface.face_count(), 2u);
  EXPECT_TRUE(plain.surface.vertex_normals.empty());
}

TEST(Obj, InconsistentNormalsAreDropped) {
  const std::string text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvn 1 0 0\nf 1//1 2//1 3//1\nf 1//2 3//1 2//1\n";
  const Geometry g = read_geometry(text, Format::Obj);
  EXPECT_EQ(g.surface.face_count(), 2u);
  EXPECT_TRUE(g.surface.vertex_normals.empty());
  // Some corners without a normal: dropped too.
  EXPECT_TRUE(read_geometry("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2 3//1\n").surface.vertex_normals.empty());
}

// ---------------------------------------------------------------- errors

TEST(Errors, Truncated) {
  read_error("OFF\n4 1 0\n0 0 0\n1 0 0\n", Format::Auto, {"truncated", {"line 4", "2 of the 4"}});
  read_error("OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", Format::Auto, {"truncated", {"1 of the 2"}});
  read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1", Format::Auto, {"truncated", {"line 5", "vertex 2"}});
  read_error("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
             "property float z\nend_header\n0 0 0\n",
             Format::Auto, {"truncated", {"1 of the 3"}});
  read_error("MeshVersionFormatted 2\nDimension 3\nVertices\n3\n0 0 0 0\n", Format::Auto,
             {"truncated", {"vertex 1"}});

  // Binary short reads name the byte offset and the record.
  const std::string ply = write_geometry(surface_geometry(with_labels(polygon_mesh())), Format::Ply);
  const InputError e = read_error(ply.substr(0, ply.size() - 3), Format::Auto,
                                  {"truncated", {"face 2", "byte offset"}});
  EXPECT_TRUE(e.where().byte_offset.has_value());
  EXPECT_EQ(e.where().element, 2);
  const std::string stl = write_geometry(surface_geometry(float_exact_mesh()), Format::Stl);
  read_error(stl.substr(0, stl.size() - 1), Format::Stl, {"truncated", {"2 facets (184 bytes)", "183 bytes"}});
  read_error(stl.substr(0, 50), Format::Stl, {"truncated", {"84-byte header"}});
}

TEST(Errors, MalformedNumber) {
  const InputError e = read_error("OFF\n3 1 0\n0 0 0\n1 abc 0\n0 1 0\n3 0 1 2\n", Format::Auto,
                                  {"malformed_number", {"line 4", "vertex 1", "'abc'"}});
  EXPECT_EQ(e.where().line, 4);
  EXPECT_EQ(e.where().element, 1);
  EXPECT_EQ(e.where().element_kind, "vertex");
  read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 x 2\n", Format::Auto,
             {"malformed_number", {"line 6", "face 0"}});
  read_error("v 0 0 0\nv 1 0 0\nv 1 1.5.3 0\n", Format::Auto, {"malformed_number", {"line 3", "vertex 2"}});
  read_error("1 2 3\n4 5 6\n7 8e 9\n", Format::Auto, {"malformed_number", {"line 3", "point 2"}});
  read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3x\n", Format::Auto, {"malformed_number", {"line 4", "face 0"}});
  read_error("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 zero\n", Format::Auto,
             {"malformed_number", {"line 4", "facet 0"}});
}

TEST(Errors, NonFinite) {
  const InputError e = read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 nan 0\n3 0 1 2\n", Format::Auto,
                                  {"non_finite", {"line 5: vertex 2 has a non-finite coordinate 'nan'"}});
  EXPECT_EQ(e.where().line, 5);
  read_error("OFF\n3 1 0\n0 0 0\n1 0 inf\n0 1 0\n3 0 1 2\n", Format::Off, {"non_finite", {"vertex 1", "line 4"}});
  read_error("v 0 0 0\nv 1e999 0 0\n", Format::Auto, {"non_finite", {"line 2", "vertex 1"}});
  read_error("1 2 3\n-Infinity 0 0\n", Format::Auto, {"non_finite", {"line 2", "point 1"}});

  Bytes b{"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
          "property float z\nend_header\n"};
  b.put(0.f).put(0.f).put(0.f).put(1.f).put(std::nanf("")).put(0.f);
  const InputError p = read_error(b.data, Format::Auto, {"non_finite", {"vertex 1", "byte offset"}});
  EXPECT_TRUE(p.where().byte_offset.has_value());

  std::string stl = write_geometry(surface_geometry(float_exact_mesh()), Format::Stl);
  const float inf = INFINITY;
  std::memcpy(stl.data() + 84 + 50 + 12 + 4, &inf, 4);  // facet 1, vertex 0, y
  read_error(stl, Format::Auto, {"non_finite", {"facet 1", "byte offset 146"}});
}

// Mutated files (bytes changed, flipped, cut, duplicated, or tokens such as
// "nan", "-1", "1e999" and header keywords inserted) of every readable format:
// reading one must either succeed or throw InputError, nothing else. A fixed
// seed keeps the run the same; millions of such mutants ran clean under the
// sanitizers when this was written.
TEST(Errors, MutatedFilesOnlyRaiseInputErrors) {
  Geometry surface = surface_geometry(fixtures::uv_sphere(4, 6));
  Geometry points = surface_geometry(fixtures::uv_sphere(3, 4));
  points.surface.face_start.assign(1, 0);
  points.surface.face_vertices.clear();
  points.surface.vertex_normals = points.surface.positions;
  Geometry volume;
  volume.volume = fixtures::cube_tets();
  std::vector<std::string> seeds;
  WriteOptions ascii;
  ascii.ascii = true;
  for (Format f : {Format::Off, Format::Obj, Format::Ply, Format::Stl, Format::Draco}) seeds.push_back(write_geometry(surface, f));
  seeds.push_back(write_geometry(surface, Format::Ply, ascii));
  seeds.push_back(write_geometry(surface, Format::Stl, ascii));
  seeds.push_back(write_geometry(points, Format::Xyz));
  seeds.push_back(write_geometry(points, Format::Pwn));
  seeds.push_back(write_geometry(volume, Format::Medit));
  const std::vector<std::string> tokens = {"-1", "0", "1e999", "nan", "-0", "4294967296", "99999999999999999999", "1e-400",
                                           "3", "\n", " ", "#", "ply", "end_header", "element face 1000000000",
                                           "property list uchar int vertex_indices", "-2147483648", "1.5", "+", "\r\n",
                                           "OFF", "v", "f", "vn", "//", "/", "solid", "endloop", "Vertices", "Tetrahedra"};
  std::mt19937_64 rng(7);
  std::size_t accepted = 0, refused = 0;
  for (int run = 0; run < 50000; ++run) {
    std::string b = seeds[rng() % seeds.size()];
    for (int m = 0, mutations = 1 + int(rng() % 4); m < mutations && !b.empty(); ++m) {
      const std::size_t at = rng() % b.size();
      switch (rng() % 6) {
        case 0: b[at] = char(rng()); break;
        case 1: b[at] = char(b[at] ^ (1 << (rng() % 8))); break;
        case 2: b.resize(at); break;
        case 3: b.insert(at, tokens[rng() % tokens.size()]); break;
        case 4: b.erase(at, 1 + rng() % 16); break;
        default: b.insert(at, b.substr(rng() % b.size(), 1 + rng() % 32)); break;
      }
    }
    try {
      read_geometry(b);
      ++accepted;
    } catch (const InputError&) {
      ++refused;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "mutant " << run << " threw a non-input error: " << e.what();
    }
  }
  // Both outcomes occur, so the mutants neither all break nor all survive.
  EXPECT_GT(accepted, 100u);
  EXPECT_GT(refused, 100u);
}

TEST(Errors, CoordinateOutOfRange) {
  // Finite, but areas and volumes of such values overflow.
  const InputError e = read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 -2e200 0\n3 0 1 2\n", Format::Auto,
                                  {"coordinate_out_of_range", {"vertex 2", "-2e+200"}});
  EXPECT_EQ(e.where().element, 2);
  read_error("1 2 3\n1e31 0 0\n", Format::Auto, {"coordinate_out_of_range", {"vertex 1"}});
  // At the bound, and far below 1 in magnitude: accepted.
  EXPECT_EQ(read_geometry("OFF\n3 1 0\n0 0 0\n1e30 0 0\n0 1e-300 0\n3 0 1 2\n").surface.vertex_count(), 3u);
}

TEST(Errors, IndexOutOfRangeAndNegative) {
  const InputError e = read_error("OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 7 2\n", Format::Auto,
                                  {"index_out_of_range", {"face 1 refers to vertex 7 but the file has 3 vertices (line 7)"}});
  EXPECT_EQ(e.where().element, 1);
  EXPECT_EQ(e.where().element_kind, "face");
  read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n", Format::Auto, {"negative_index", {"face 0", "-1", "line 6"}});
  read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n", Format::Auto,
             {"index_out_of_range", {"face 1 refers to vertex 4 but the file has 3 vertices (line 5)"}});
  read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 -5 3\n", Format::Auto, {"index_out_of_range", {"face 0", "line 4"}});
  read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", Format::Auto, {"index_out_of_range", {"face 0", "line 4"}});
  read_error("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
             "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
             Format::Auto, {"index_out_of_range", {"face 0 refers to vertex 3", "(line 13)"}});
  read_error("MeshVersionFormatted 2\nDimension 3\nVertices\n4\n0 0 0 0\n1 0 0 0\n0 1 0 0\n0 0 1 0\n"
             "Tetrahedra\n1\n1 2 3 5 1\nEnd\n",
             Format::Auto, {"index_out_of_range", {"tetrahedron 0 refers to vertex 5", "(line 11)"}});
}

TEST(Errors, ExtraData) {
  read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n1 1 1.5\n3 0 1 2\n", Format::Auto,
             {"extra_data", {"line 6", "more vertex lines than the 3 declared"}});
  read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 2\n", Format::Auto, {"extra_data", {"line 7"}});
  std::string ply = write_geometry(surface_geometry(polygon_mesh()), Format::Ply);
  const std::size_t size = ply.size();
  read_error(ply + "xy", Format::Auto, {"extra_data", {"byte offset " + std::to_string(size), "2 unexpected bytes"}});
  std::string stl = write_geometry(surface_geometry(float_exact_mesh()), Format::Stl);
  read_error(stl + std::string(7, '\0'), Format::Stl, {"extra_data", {"byte offset 184", "7 unexpected bytes"}});
  read_error("1 2 3\n4 5 6 7\n", Format::Auto, {"extra_data", {"line 2", "point 1"}});
}

TEST(Errors, HeaderAndFaceProblems) {
  read_error("OFX\n3 1 0\n", Format::Off, {"malformed_header", {"line 1"}});
  read_error("OFF\nthree 1 0\n", Format::Auto, {"malformed_header", {"line 2"}});
  read_error("4OFF\n3 1 0\n", Format::Auto, {"malformed_header", {"3-dimensional"}});
  read_error("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n", Format::Auto,
             {"malformed_header", {"line 4", "'quad'"}});
  read_error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", Format::Auto,
             {"malformed_header", {"end_header"}});
  read_error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
             Format::Auto, {"malformed_header", {"x, y or z"}});
  read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n", Format::Auto, {"bad_face", {"face 0", "line 6"}});
  read_error("v 0 0 0\nv 1 0 0\nf 1 2\n", Format::Auto, {"bad_face", {"face 0", "line 3"}});
  read_error("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid\n",
             Format::Auto, {"bad_face", {"facet 0"}});
  read_error("solid x\nfacet normal 0 0 1\nouter lop\n", Format::Auto, {"malformed_syntax", {"line 3", "'lop'"}});
}

// A reader polls the job's cancellation as it goes, so a cancel does not wait
// for a large file to be parsed.
TEST(Cancellation, ReadersStopWhenTheJobIsCancelled) {
  struct AlwaysCancelled final : varimesh::Progress {
    void report(std::string_view, double, const varimesh::Figures&) override {}
    bool cancel_requested() const override { return true; }
  } cancelled;
  PolygonMesh grid;
  for (int i = 0; i < 300; ++i)
    for (int j = 0; j < 300; ++j) grid.positions.push_back({double(i), double(j), 0});
  for (int i = 0; i + 1 < 300; ++i)
    for (int j = 0; j + 1 < 300; ++j) {
      const Index a = i * 300 + j, t[3] = {a, a + 1, a + 300};
      grid.add_face(t, 3);
    }
  for (Format format : {Format::Off, Format::Obj, Format::Ply, Format::Stl}) {
    const std::string bytes = write_geometry(surface_geometry(grid), format);
    EXPECT_NO_THROW(read_geometry(bytes)) << format_name(format);
    varimesh::CancellationScope scope(cancelled);
    EXPECT_THROW(read_geometry(bytes), varimesh::Cancelled) << format_name(format);
  }
}

TEST(Errors, Empty) {
  read_error("OFF\n0 0 0\n", Format::Auto, {"empty", {"no vertices"}});
  read_error("# nothing\n", Format::Obj, {"empty", {}});
  read_error("", Format::Xyz, {"empty", {}});
  read_error("solid x\nendsolid x\n", Format::Auto, {"empty", {}});
}

TEST(Errors, LimitsAndForgedCountsFailFast) {
  const auto start = std::chrono::steady_clock::now();
  read_error("OFF\n4000000000000 1 0\n0 0 0\n", Format::Auto, {"too_large", {"4000000000000 vertices"}});
  ReadOptions small;
  small.max_vertices = 2;
  read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", Format::Auto, {"too_large", {"limit of 2"}}, small);
  read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\n", Format::Auto, {"too_large", {"line 3"}}, small);
  read_error("OFF\n190000000 1 0\n0 0 0\n", Format::Auto, {"truncated", {"1 of the 190000000"}});

  Bytes ply{"ply\nformat binary_little_endian 1.0\nelement vertex 199999999\nproperty float x\n"
            "property float y\nproperty float z\nend_header\n"};
  ply.put(1.f).put(2.f).put(3.f);
  read_error(ply.data, Format::Auto, {"truncated", {"199999999", "12 bytes follow"}});
  Bytes grid{"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
             "property float z\nelement range_grid 4000000000000000000\nproperty list uchar int vertex_indices\n"
             "end_header\n"};
  grid.put(1.f).put(2.f).put(3.f);
  read_error(grid.data, Format::Auto, {"truncated", {"range_grid"}});

  std::string stl(80, ' ');
  Bytes count{stl};
  count.put(std::uint32_t(350'000'000));
  read_error(count.data + std::string(50, '\0'), Format::Stl, {"truncated", {"350000000 facets"}});
  Bytes huge{stl};
  huge.put(std::uint32_t(4'000'000'000u));
  read_error(huge.data, Format::Stl, {"too_large", {"4000000000"}});
  read_error("MeshVersionFormatted 2\nDimension 3\nVertices\n999999999999\n", Format::Auto, {"too_large", {}});
  // Forged counts must fail before any allocation or scan proportional to them:
  // seconds here would mean the reader trusted the header.
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(10));
}

// ---------------------------------------------------------------- shared data

const std::filesystem::path kShared = VARIMESH_SHARED_DATA;

Geometry read_shared(const std::string& relative) {
  std::ifstream in(kShared / relative, std::ios::binary);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return read_geometry(buffer.str());
}

#define SKIP_WITHOUT_SHARED_DATA()                                                    \
  if (!std::filesystem::is_directory(kShared)) GTEST_SKIP() << kShared << " is absent"

TEST(SharedData, Meshes) {
  SKIP_WITHOUT_SHARED_DATA();
  struct Case {
    const char* file;
    Format format;
    std::size_t vertices, faces;
  };
  for (const Case& c : {Case{"meshes/bunny.off", Format::Off, 34835, 69666},
                        Case{"meshes/bun_zipper.ply", Format::Ply, 35947, 69451},
                        Case{"meshes/decimated-max.obj", Format::Obj, 5272, 10540},
                        Case{"meshes/double-torus-example.off", Format::Off, 231, 220},
                        Case{"meshes/fandisk_quads.off", Format::Off, 766, 764}}) {
    SCOPED_TRACE(c.file);
    const Geometry g = read_shared(c.file);
    EXPECT_EQ(g.source_format, c.format);
    EXPECT_EQ(g.surface.vertex_count(), c.vertices);
    EXPECT_EQ(g.surface.face_count(), c.faces);
  }
  const Geometry torus = read_shared("meshes/double-torus-example.off");
  std::size_t quads = 0;
  for (std::size_t f = 0; f < torus.surface.face_count(); ++f) quads += torus.surface.degree(f) == 4;
  EXPECT_EQ(quads, 202u);
}

TEST(SharedData, PointSets) {
  SKIP_WITHOUT_SHARED_DATA();
  const Geometry hippo = read_shared("points/hippo1.ply");
  EXPECT_TRUE(hippo.is_point_set());
  EXPECT_EQ(hippo.surface.vertex_count(), 6104u);
  EXPECT_EQ(hippo.surface.vertex_normals.size(), 6104u);

  const Geometry kitten = read_shared("points/kitten.xyz");
  EXPECT_EQ(kitten.source_format, Format::Pwn);
  EXPECT_EQ(kitten.surface.vertex_count(), 5210u);
  EXPECT_EQ(kitten.surface.vertex_normals.size(), 5210u);

  const Geometry scan = read_shared("points/bunny_range_scans/bun000.ply");
  EXPECT_TRUE(scan.is_point_set());
  EXPECT_EQ(scan.surface.vertex_count(), 40256u);

  const Geometry sphere = read_shared("points/sphere_20k.xyz");
  EXPECT_EQ(sphere.source_format, Format::Xyz);
  EXPECT_EQ(sphere.surface.vertex_count(), 21000u);
}

}  // namespace
}  // namespace varimesh
