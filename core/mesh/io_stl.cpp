// STL, ascii ("solid" ... "endsolid") and binary (80-byte header, facet count,
// 50 bytes per facet). STL has no shared vertices: equal positions are welded.
#include <bit>
#include <cctype>
#include <cmath>

#include "mesh/convert.h"
#include "mesh/io_detail.h"

namespace varimesh::io_detail {
namespace {

constexpr std::size_t kBinaryHeader = 84;
constexpr std::size_t kBinaryFacet = 50;
constexpr std::size_t kAsciiProbe = 64 * 1024;

bool same_word(std::string_view token, std::string_view word) {
  if (token.size() != word.size()) return false;
  for (std::size_t i = 0; i < word.size(); ++i)
    if (char(std::tolower(static_cast<unsigned char>(token[i]))) != word[i]) return false;
  return true;
}

// Binary headers may start with "solid" too; an ascii file also says "facet"
// (or "endsolid" when it is empty) early on.
bool looks_ascii(std::string_view bytes) {
  TextCursor cursor(bytes.substr(0, kAsciiProbe), '\0');
  if (!cursor.next_line() || !same_word(cursor.token(), "solid")) return false;
  const std::string_view head = bytes.substr(0, kAsciiProbe);
  return head.find("facet") != std::string_view::npos || head.find("FACET") != std::string_view::npos ||
         head.find("endsolid") != std::string_view::npos || head.find("ENDSOLID") != std::string_view::npos;
}

// ---------------------------------------------------------------- welding

// Welds vertices that have exactly the same position (STL has no index list).
// -0.0 and 0.0 are the same position.
class VertexWelder {
 public:
  explicit VertexWelder(std::vector<Point3>& positions) : positions_(positions) {}
  Index add(const Point3& p);

 private:
  void grow();
  std::vector<Point3>& positions_;
  std::vector<Index> slots_;  // open addressing, -1 = empty
};

std::uint64_t hash_point(const Point3& p) {
  std::uint64_t h = 0x9e3779b97f4a7c15ull;
  for (double c : p) {
    h ^= std::bit_cast<std::uint64_t>(c + 0.0);  // + 0.0 turns -0.0 into 0.0
    h *= 0xff51afd7ed558ccdull;
    h ^= h >> 32;
  }
  return h;
}

Index VertexWelder::add(const Point3& q) {
  const Point3 p{q[0] + 0.0, q[1] + 0.0, q[2] + 0.0};
  if ((positions_.size() + 1) * 2 > slots_.size()) grow();
  const std::size_t mask = slots_.size() - 1;
  for (std::size_t i = hash_point(p) & mask;; i = (i + 1) & mask) {
    if (slots_[i] < 0) {
      slots_[i] = Index(positions_.size());
      positions_.push_back(p);
      return slots_[i];
    }
    if (positions_[std::size_t(slots_[i])] == p) return slots_[i];
  }
}

void VertexWelder::grow() {
  slots_.assign(std::max<std::size_t>(64, slots_.size() * 2), -1);
  const std::size_t mask = slots_.size() - 1;
  for (std::size_t v = 0; v < positions_.size(); ++v) {
    std::size_t i = hash_point(positions_[v]) & mask;
    while (slots_[i] >= 0) i = (i + 1) & mask;
    slots_[i] = Index(v);
  }
}

// ---------------------------------------------------------------- ascii

class AsciiStlReader {
 public:
  AsciiStlReader(std::string_view bytes, const ReadOptions& options)
      : cursor_(bytes, '\0'), options_(options), welder_(mesh_.positions) {}

  Geometry read() {
    cursor_.next_line();
    expect("solid", {});
    cursor_.rest_of_line();  // the solid's name
    for (;;) {
      const std::string_view t = cursor_.token_any_line();
      if (same_word(t, "facet")) {
        facet();
      } else if (same_word(t, "endsolid")) {
        cursor_.rest_of_line();
        if (!cursor_.next_line()) break;
        expect("solid", {});  // several solids may follow each other
        cursor_.rest_of_line();
      } else {
        unexpected(t, "'facet' or 'endsolid'", {});
      }
    }
    require_vertices(mesh_.vertex_count(), "STL");
    Geometry geometry;
    geometry.surface = std::move(mesh_);
    return geometry;
  }

 private:
  void facet() {
    const Element element{"facet", std::int64_t(mesh_.face_count())};
    check_count(mesh_.face_count() + 1, options_.max_faces, "facets", cursor_.place());
    expect("normal", element);
    for (int i = 0; i < 3; ++i)
      if (cursor_.token().empty()) cursor_.fail_missing(element, "normal component");
    expect("outer", element);
    expect("loop", element);
    std::size_t corners = 0;
    for (std::string_view t = cursor_.token_any_line(); !same_word(t, "endloop"); t = cursor_.token_any_line()) {
      if (!same_word(t, "vertex")) unexpected(t, "'vertex' or 'endloop'", element);
      const Point3 p = cursor_.triple(element, "coordinate");
      check_count(mesh_.positions.size() + 1, options_.max_vertices, "vertices", cursor_.place());
      check_corner_total(mesh_.face_vertices.size() + 1, cursor_.place());
      mesh_.face_vertices.push_back(welder_.add(p));
      ++corners;
    }
    check_face_degree(corners, element, cursor_.place());
    mesh_.face_start.push_back(Index(mesh_.face_vertices.size()));
    expect("endfacet", element);
  }

  void expect(std::string_view word, Element element) {
    const std::string_view t = cursor_.token_any_line();
    if (!same_word(t, word)) unexpected(t, "'" + std::string(word) + "'", element);
  }

  [[noreturn]] void unexpected(std::string_view token, const std::string& expected, Element element) {
    const std::string inside = element.kind.empty() ? "" : describe(element) + ": ";
    if (token.empty())
      fail_at("truncated", cursor_.place(), element,
              inside + "the file ends where " + expected + " was expected");
    fail_at("malformed_syntax", cursor_.place(), element,
            inside + "expected " + expected + ", found " + quote(token));
  }

  TextCursor cursor_;
  const ReadOptions& options_;
  PolygonMesh mesh_;
  VertexWelder welder_;
};

// ---------------------------------------------------------------- binary

std::uint64_t binary_facet_count(std::string_view bytes, const ReadOptions& options) {
  if (bytes.size() < kBinaryHeader)
    fail_at("truncated", Place::at_byte(bytes.size()), {},
            "a binary STL starts with an 84-byte header but the file has " +
                std::to_string(bytes.size()) + " bytes");
  const std::uint64_t count = ByteReader(bytes, 80, false).read<std::uint32_t>({});
  check_count(count, options.max_faces, "facets", Place::at_byte(80));
  const std::uint64_t expected = kBinaryHeader + kBinaryFacet * count;
  if (bytes.size() < expected)
    fail_at("truncated", Place::at_byte(bytes.size()), {},
            "the header declares " + std::to_string(count) + " facets (" + std::to_string(expected) +
                " bytes) but the file has " + std::to_string(bytes.size()) + " bytes");
  if (bytes.size() > expected)
    fail_at("extra_data", Place::at_byte(expected), {},
            std::to_string(bytes.size() - expected) + " unexpected bytes after the " +
                std::to_string(count) + " declared facets");
  return count;
}

Geometry read_binary(std::string_view bytes, const ReadOptions& options) {
  const std::uint64_t count = binary_facet_count(bytes, options);
  Geometry geometry;
  PolygonMesh& mesh = geometry.surface;
  mesh.face_start.reserve(count + 1);  // the size check above bounds count
  mesh.face_vertices.reserve(3 * count);
  VertexWelder welder(mesh.positions);
  ByteReader reader(bytes, kBinaryHeader, false);
  for (std::uint64_t f = 0; f < count; ++f) {
    CancellationScope::poll(f);
    const Element element{"facet", std::int64_t(f)};
    reader.skip(12, element);  // the stored normal is recomputed from positions anyway
    for (int corner = 0; corner < 3; ++corner) {
      const Place place = reader.place();
      Point3 p;
      for (double& c : p) c = reader.read<float>(element);
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
        fail_at("non_finite", place, element, describe(element) + " has a non-finite coordinate");
      mesh.face_vertices.push_back(welder.add(p));
    }
    mesh.face_start.push_back(Index(mesh.face_vertices.size()));
    reader.skip(2, element);  // attribute byte count
  }
  check_count(mesh.positions.size(), options.max_vertices, "distinct vertices", reader.place());
  require_vertices(mesh.vertex_count(), "STL");
  return geometry;
}

// ---------------------------------------------------------------- writers

Vector3 facet_normal(const TriangleMesh& mesh, std::size_t t) {
  const auto& [a, b, c] = mesh.triangles[t];
  const Point3& p = mesh.positions[std::size_t(a)];
  const Point3& q = mesh.positions[std::size_t(b)];
  const Point3& r = mesh.positions[std::size_t(c)];
  const Vector3 u{q[0] - p[0], q[1] - p[1], q[2] - p[2]};
  const Vector3 v{r[0] - p[0], r[1] - p[1], r[2] - p[2]};
  Vector3 n{u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
  const double length = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  if (length > 0)
    for (double& x : n) x /= length;
  return n;
}

std::string write_binary(const TriangleMesh& mesh) {
  std::string out = "binary STL written by varimesh";  // must not start with "solid"
  out.resize(80, ' ');
  out.reserve(kBinaryHeader + kBinaryFacet * mesh.face_count());
  append_le(out, std::uint32_t(mesh.face_count()));
  for (std::size_t t = 0; t < mesh.face_count(); ++t) {
    for (double c : facet_normal(mesh, t)) append_le(out, float(c));
    for (Index v : mesh.triangles[t])
      for (double c : mesh.positions[std::size_t(v)]) append_le(out, float(c));
    append_le(out, std::uint16_t(0));
  }
  return out;
}

std::string write_ascii(const TriangleMesh& mesh) {
  std::string out = "solid varimesh\n";
  out.reserve(mesh.face_count() * 250 + 64);
  for (std::size_t t = 0; t < mesh.face_count(); ++t) {
    out += "facet normal ";
    append_triple(out, facet_normal(mesh, t));
    out += "\n outer loop\n";
    for (Index v : mesh.triangles[t]) {
      out += "  vertex ";
      append_triple(out, mesh.positions[std::size_t(v)]);
      out += '\n';
    }
    out += " endloop\nendfacet\n";
  }
  return out + "endsolid varimesh\n";
}

}  // namespace

Geometry read_stl(std::string_view bytes, const ReadOptions& options) {
  if (!is_exact_binary_stl(bytes) && looks_ascii(bytes)) return AsciiStlReader(bytes, options).read();
  return read_binary(bytes, options);
}

std::string write_stl(const PolygonMesh& mesh, bool ascii) {
  const TriangleMesh triangles = triangulate(mesh);
  return ascii ? write_ascii(triangles) : write_binary(triangles);
}

}  // namespace varimesh::io_detail
