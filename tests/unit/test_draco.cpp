#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <tuple>

#include "common/error.h"
#include "fixtures/shapes.h"
#include "mesh/draco_codec.h"
#include "mesh/statistics.h"

namespace varimesh {
namespace {

WriteOptions options(int position_bits, int level, int normal_bits = 10) {
  WriteOptions o;
  o.position_quantization = position_bits;
  o.normal_quantization = normal_bits;
  o.compression_level = level;
  return o;
}

double extent(const PolygonMesh& mesh) {
  double lo = HUGE_VAL, hi = -HUGE_VAL;
  for (const Point3& p : mesh.positions)
    for (double x : p) lo = std::min(lo, x), hi = std::max(hi, x);
  return hi - lo;
}

double distance(const Point3& a, const Point3& b) {
  return std::max({std::abs(a[0] - b[0]), std::abs(a[1] - b[1]), std::abs(a[2] - b[2])});
}

// For each decoded vertex, the original vertex nearest to it (the fixtures'
// vertices are far apart compared with the quantization step). Records the
// largest coordinate error.
std::vector<Index> match_vertices(const PolygonMesh& original, const PolygonMesh& decoded,
                                  double& max_error) {
  max_error = 0;
  std::vector<Index> match(decoded.vertex_count());
  for (std::size_t d = 0; d < decoded.vertex_count(); ++d) {
    double best = HUGE_VAL;
    for (std::size_t o = 0; o < original.vertex_count(); ++o) {
      const double e = distance(decoded.positions[d], original.positions[o]);
      if (e < best) best = e, match[d] = Index(o);
    }
    max_error = std::max(max_error, best);
  }
  return match;
}

// A triangle as original vertex indices, rotated to start at the smallest
// (orientation kept), with its label.
using LabelledTriangle = std::tuple<Index, Index, Index, Index>;

LabelledTriangle canonical(Index a, Index b, Index c, Index label) {
  while (a > b || a > c) std::tie(a, b, c) = std::make_tuple(b, c, a);
  return {a, b, c, label};
}

std::multiset<LabelledTriangle> triangles_of(const PolygonMesh& mesh, const std::vector<Index>& map) {
  std::multiset<LabelledTriangle> out;
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    const Index* v = mesh.face(f);
    const Index label = mesh.face_labels.empty() ? -1 : mesh.face_labels[f];
    for (std::size_t k = 1; k + 1 < mesh.degree(f); ++k)  // fan, as the encoder does
      out.insert(canonical(map[v[0]], map[v[k]], map[v[k + 1]], label));
  }
  return out;
}

std::vector<Index> identity(std::size_t n) {
  std::vector<Index> map(n);
  for (std::size_t i = 0; i < n; ++i) map[i] = Index(i);
  return map;
}

// A sphere with unit normals, three face labels in bands and a vertex label.
PolygonMesh labelled_sphere() {
  PolygonMesh mesh = fixtures::uv_sphere(12, 16);
  for (const Point3& p : mesh.positions) {
    mesh.vertex_normals.push_back(p);  // unit sphere: the position is the normal
    mesh.vertex_labels.push_back(p[0] > 0 ? 100 : -7);
  }
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    const double z = mesh.positions[mesh.face(f)[0]][2] + mesh.positions[mesh.face(f)[1]][2];
    mesh.face_labels.push_back(z > 0.5 ? 1 : z < -0.5 ? 3 : 2);
  }
  return mesh;
}

struct RoundTrip {
  Geometry decoded;
  std::vector<Index> match;  // decoded vertex -> original vertex
  double max_error = 0;
};

RoundTrip round_trip(const PolygonMesh& mesh, const WriteOptions& o) {
  RoundTrip r;
  r.decoded = decode_draco(encode_draco(mesh, o));
  r.match = match_vertices(mesh, r.decoded.surface, r.max_error);
  return r;
}

TEST(Draco, SphereWithNormalsAndLabelsAtEveryLevel) {
  const PolygonMesh mesh = labelled_sphere();
  for (int level = 0; level <= 10; ++level) {
    SCOPED_TRACE("compression level " + std::to_string(level));
    const RoundTrip r = round_trip(mesh, options(14, level));
    const PolygonMesh& out = r.decoded.surface;
    EXPECT_EQ(r.decoded.source_format, Format::Draco);
    EXPECT_FALSE(r.decoded.is_point_set());
    // Label borders are attribute seams, not cuts: no vertex is duplicated.
    EXPECT_EQ(out.vertex_count(), mesh.vertex_count());
    EXPECT_LE(r.max_error, 2.0 / (1 << 14));
    ASSERT_EQ(out.face_labels.size(), out.face_count());
    EXPECT_EQ(triangles_of(out, r.match), triangles_of(mesh, identity(mesh.vertex_count())));

    ASSERT_EQ(out.vertex_normals.size(), out.vertex_count());
    ASSERT_EQ(out.vertex_labels.size(), out.vertex_count());
    for (std::size_t v = 0; v < out.vertex_count(); ++v) {
      const Vector3& n = out.vertex_normals[v];
      const Vector3& expected = mesh.vertex_normals[r.match[v]];
      const double cosine = n[0] * expected[0] + n[1] * expected[1] + n[2] * expected[2];
      EXPECT_GT(cosine, std::cos(0.5 * 3.14159 / 180)) << "vertex " << v;  // 10 bits: < 0.5 degree
      EXPECT_EQ(out.vertex_labels[v], mesh.vertex_labels[r.match[v]]);
    }
  }
}

TEST(Draco, SequentialCoderKeepsOrder) {
  PolygonMesh mesh = fixtures::torus(12, 8);
  const RoundTrip r = round_trip(mesh, options(16, 0));  // speed 10: sequential
  const PolygonMesh& out = r.decoded.surface;
  ASSERT_EQ(out.vertex_count(), mesh.vertex_count());
  EXPECT_EQ(r.match, identity(mesh.vertex_count()));
  EXPECT_EQ(out.face_vertices, mesh.face_vertices);
  EXPECT_TRUE(out.face_labels.empty());
  EXPECT_TRUE(out.vertex_normals.empty());
}

TEST(Draco, PolygonsAreFanTriangulatedWithTheirLabels) {
  PolygonMesh mesh = fixtures::double_torus();  // quads
  for (std::size_t f = 0; f < mesh.face_count(); ++f) mesh.face_labels.push_back(Index(f % 5));
  const RoundTrip r = round_trip(mesh, options(12, 7));
  EXPECT_EQ(r.decoded.surface.face_count(), 2 * mesh.face_count());
  EXPECT_LE(r.max_error, extent(mesh) / double(1 << 12));
  EXPECT_EQ(triangles_of(r.decoded.surface, r.match), triangles_of(mesh, identity(mesh.vertex_count())));
}

TEST(Draco, NonManifoldMeshKeepsItsTriangles) {
  PolygonMesh mesh = fixtures::cubes_touching_at_vertex();
  mesh.face_labels.assign(mesh.face_count(), 4);
  mesh.face_labels[3] = 9;
  for (int level : {0, 7, 10}) {
    const RoundTrip r = round_trip(mesh, options(14, level));
    // Edgebreaker may give the shared vertex one copy per fan, but every
    // triangle comes back at its place with its label.
    EXPECT_EQ(triangles_of(r.decoded.surface, r.match),
              triangles_of(mesh, identity(mesh.vertex_count())));
  }
}

TEST(Draco, QuantizationErrorIsBoundedByTheStep) {
  const PolygonMesh mesh = fixtures::uv_sphere(10, 14, 3.0);
  for (int bits : {6, 8, 11, 14, 20}) {
    const RoundTrip r = round_trip(mesh, options(bits, 7));
    EXPECT_LE(r.max_error, extent(mesh) / double(1 << bits)) << bits << " bits";
  }
  const RoundTrip lossless = round_trip(mesh, options(0, 7));  // float32 positions
  EXPECT_LE(lossless.max_error, 3.0 * 1.2e-7);
  EXPECT_EQ(lossless.decoded.surface.face_count(), mesh.face_count());
}

// Level 0 is the sequential coder, higher levels edgebreaker, which is far
// smaller. Sizes are not monotonic among edgebreaker levels (10 can be a little
// larger than 7), and with face labels every level uses edgebreaker, so only
// "level > 0 beats level 0 without labels" is checked; decoding at every level
// is checked in SphereWithNormalsAndLabelsAtEveryLevel.
TEST(Draco, EdgebreakerLevelsAreSmallerThanLevelZero) {
  const PolygonMesh plain = fixtures::uv_sphere(30, 40);
  const std::size_t sequential = encode_draco(plain, options(14, 0)).size();
  for (int level : {1, 5, 10}) EXPECT_LT(encode_draco(plain, options(14, level)).size(), sequential / 2);
}

TEST(Draco, PointCloudWithNormals) {
  PolygonMesh cloud;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 500; ++i) {
    Point3 p{u(rng), u(rng), u(rng)};
    const double n = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    cloud.positions.push_back(p);
    cloud.vertex_normals.push_back({p[0] / n, p[1] / n, p[2] / n});
    cloud.vertex_labels.push_back(i % 3);
  }
  for (int level : {0, 5, 10}) {
    SCOPED_TRACE("compression level " + std::to_string(level));
    const RoundTrip r = round_trip(cloud, options(16, level));
    const PolygonMesh& out = r.decoded.surface;
    EXPECT_TRUE(r.decoded.is_point_set());
    ASSERT_EQ(out.vertex_count(), cloud.vertex_count());
    EXPECT_LE(r.max_error, extent(cloud) / double(1 << 16));
    EXPECT_EQ(std::set<Index>(r.match.begin(), r.match.end()).size(), cloud.vertex_count());
    ASSERT_EQ(out.vertex_normals.size(), out.vertex_count());
    ASSERT_EQ(out.vertex_labels.size(), out.vertex_count());
    for (std::size_t v = 0; v < out.vertex_count(); ++v) {
      const Vector3& n = out.vertex_normals[v];
      const Vector3& expected = cloud.vertex_normals[r.match[v]];
      EXPECT_NEAR(n[0] * n[0] + n[1] * n[1] + n[2] * n[2], 1.0, 1e-12);
      EXPECT_GT(n[0] * expected[0] + n[1] * expected[1] + n[2] * expected[2],
                std::cos(0.5 * 3.14159 / 180));
      EXPECT_EQ(out.vertex_labels[v], cloud.vertex_labels[r.match[v]]);
    }
  }
}

TEST(Draco, InvalidOptionsAreInputErrors) {
  const PolygonMesh cube = fixtures::unit_cube();
  for (const WriteOptions& o : {options(31, 7), options(-1, 7), options(14, 11), options(14, -1),
                                options(14, 7, 31), options(14, 7, 1)}) {
    try {
      encode_draco(cube, o);
      ADD_FAILURE() << "accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.code(), "invalid_parameter");
      EXPECT_FALSE(e.where().field.empty());
    }
  }
}

void expect_malformed_or_valid(std::string_view bytes) {
  try {
    const Geometry g = decode_draco(bytes);
    // Whatever decoded must be self-consistent.
    for (Index v : g.surface.face_vertices) {
      ASSERT_GE(v, 0);
      ASSERT_LT(std::size_t(v), g.surface.vertex_count());
    }
    ASSERT_TRUE(g.surface.face_labels.empty() || g.surface.face_labels.size() == g.surface.face_count());
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "malformed_draco");
  }
}

TEST(Draco, MalformedInput) {
  for (std::string_view bytes : {std::string_view(), std::string_view("DRACO"),
                                 std::string_view("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")}) {
    try {
      decode_draco(bytes);
      ADD_FAILURE() << "decoded";
    } catch (const InputError& e) {
      EXPECT_EQ(e.code(), "malformed_draco");
    }
  }
}

std::string draco_header(char geometry, char method, bool metadata) {
  std::string bytes = "DRACO";
  bytes += {2, 2, geometry, method, 0, char(metadata ? 0x80 : 0)};
  return bytes;
}

void expect_rejected(const std::string& bytes, const std::string& reason) {
  try {
    decode_draco(bytes);
    ADD_FAILURE() << "decoded";
  } catch (const InputError& e) {
    EXPECT_EQ(e.code(), "malformed_draco");
    EXPECT_NE(std::string(e.what()).find(reason), std::string::npos) << e.what();
  }
}

// Draco 1.5.5 allocates a point cloud for its declared count before reading the
// data (a fuzzed 342-byte file asked for 33M points, gigabytes): counts are
// bounded by the input size first, for every layout.
TEST(Draco, DecompressionBombsAreRejectedBeforeDecoding) {
  std::string cloud = draco_header(0, 0, false);
  cloud += {char(0xff), char(0xff), char(0xff), char(0x3f)};  // 2^30 points
  cloud += std::string(300, '\0');
  expect_rejected(cloud, "declares 1073741823 elements");

  std::string mesh = draco_header(1, 1, false);
  mesh += {0, char(0x80), char(0x80), char(0x80), char(0x80), 0x04};  // 2^30 vertices
  mesh += std::string(300, '\0');
  expect_rejected(mesh, "declares");
}

TEST(Draco, HostileMetadataIsRejected) {
  std::string deep = draco_header(0, 0, true);
  deep += '\0';  // no attribute metadata; the file metadata nests one child per level
  for (int level = 0; level < 200000; ++level) deep += {0, 1, 0};  // no entries, 1 child, empty name
  expect_rejected(deep, "nested too deeply");

  std::string huge = draco_header(0, 0, true);
  huge += {0, 1, 0, char(0xf0), char(0xff), char(0xff), char(0xff), 0x0f};  // a 4 GB value
  expect_rejected(huge, "ends early");
}

TEST(Draco, TruncatedDataNeverCrashes) {
  for (int level : {0, 7}) {
    const std::string bytes = encode_draco(labelled_sphere(), options(11, level));
    for (std::size_t n = 0; n < bytes.size(); ++n) {
      const std::string_view cut(bytes.data(), n);
      expect_malformed_or_valid(cut);
    }
  }
}

TEST(Draco, FlippedBytesNeverCrash) {
  std::mt19937 rng(11);
  for (const PolygonMesh& mesh : {labelled_sphere(), fixtures::unit_cube()}) {
    for (int level : {0, 5, 10}) {
      const std::string bytes = encode_draco(mesh, options(11, level));
      std::uniform_int_distribution<std::size_t> where(0, bytes.size() - 1);
      for (int trial = 0; trial < 300; ++trial) {
        std::string damaged = bytes;
        for (int k = 0; k < 1 + trial % 4; ++k) damaged[where(rng)] ^= char(1 << (rng() % 8));
        expect_malformed_or_valid(damaged);
      }
    }
  }
}

// A real scan with face labels in height bands: its statistics survive.
TEST(Draco, SharedBunnyRoundTrip) {
  const auto path = std::filesystem::path(VARIMESH_SHARED_DATA) / "meshes" / "bunny.off";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no " << path;
  std::ifstream in(path, std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  PolygonMesh mesh = read_geometry(text).surface;
  for (std::size_t f = 0; f < mesh.face_count(); ++f)
    mesh.face_labels.push_back(Index(mesh.positions[mesh.face(f)[0]][1] * 40));
  const std::string bytes = encode_draco(mesh, options(16, 7));
  EXPECT_LT(bytes.size(), text.size() / 8);
  const PolygonMesh out = decode_draco(bytes).surface;
  NullProgress progress;
  const SurfaceStatistics before = surface_statistics(mesh, {.self_intersections = false}, progress);
  const SurfaceStatistics after = surface_statistics(out, {.self_intersections = false}, progress);
  EXPECT_EQ(after.vertices, before.vertices);
  EXPECT_EQ(after.faces, before.faces);
  EXPECT_EQ(after.genus, before.genus);
  EXPECT_TRUE(after.closed && after.manifold && after.oriented);
  EXPECT_NEAR(*after.volume, *before.volume, 1e-3 * *before.volume);
  std::multiset<Index> labels_before(mesh.face_labels.begin(), mesh.face_labels.end());
  std::multiset<Index> labels_after(out.face_labels.begin(), out.face_labels.end());
  EXPECT_EQ(labels_after, labels_before);
}

}  // namespace
}  // namespace varimesh
