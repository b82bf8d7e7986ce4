// OFF (Geomview Object File Format), ASCII: "[C][N]OFF", counts, one vertex per
// line, then one face per line as "n i0 .. in-1 [color]". Colors are ignored.
#include "mesh/io_detail.h"

namespace varimesh::io_detail {
namespace {

struct OffHeader {
  bool normals = false;  // NOFF: x y z nx ny nz
  std::uint64_t vertices = 0;
  std::uint64_t faces = 0;
};

std::uint64_t header_count(TextCursor& cursor, std::string_view what) {
  const std::string_view token = cursor.token();
  std::int64_t value = 0;
  if (!parse_integer(token, value) || value < 0)
    fail_at("malformed_header", cursor.place(), {},
            "expected the number of " + std::string(what) + " in the OFF header, found " +
                (token.empty() ? std::string("end of line") : quote(token)));
  return std::uint64_t(value);
}

OffHeader read_header(TextCursor& cursor, const ReadOptions& options) {
  if (!cursor.next_line()) fail("empty", "the OFF file is empty");
  const std::string_view keyword = cursor.token();
  if (!is_off_keyword(keyword))
    fail_at("malformed_header", cursor.place(), {},
            "expected an OFF header keyword such as 'OFF', found " + quote(keyword));
  if (keyword.find('4') != std::string_view::npos || keyword.find('n') != std::string_view::npos)
    fail_at("malformed_header", cursor.place(), {},
            quote(keyword) + ": only 3-dimensional OFF files are supported");

  OffHeader header;
  header.normals = keyword.find('N') != std::string_view::npos;
  // The counts may follow the keyword on the same line.
  if (cursor.line_done() && !cursor.next_line())
    fail_at("truncated", cursor.place(), {}, "the file ends before the OFF counts line");
  header.vertices = header_count(cursor, "vertices");
  header.faces = header_count(cursor, "faces");
  check_count(header.vertices, options.max_vertices, "vertices", cursor.place());
  check_count(header.faces, options.max_faces, "faces", cursor.place());
  return header;  // the edge count, if any, is ignored
}

void read_vertices(TextCursor& cursor, const OffHeader& header, PolygonMesh& mesh) {
  reserve_bounded(mesh.positions, header.vertices, cursor.bytes_left(), 6);
  if (header.normals) reserve_bounded(mesh.vertex_normals, header.vertices, cursor.bytes_left(), 12);
  for (std::uint64_t v = 0; v < header.vertices; ++v) {
    if (!cursor.next_line()) cursor.fail_truncated(v, header.vertices, "vertices");
    const Element element{"vertex", std::int64_t(v)};
    Point3 p;
    for (double& c : p) c = cursor.real(element, "coordinate");
    mesh.positions.push_back(p);
    if (header.normals) {
      Vector3 n;
      for (double& c : n) c = cursor.real(element, "normal component");
      mesh.vertex_normals.push_back(n);
    }
    // Whatever follows (colors, texture coordinates) is ignored.
  }
}

// The leading "n" of a face line. A line of real numbers here means the file has
// more vertex lines than its header declares.
std::uint64_t face_degree(TextCursor& cursor, const OffHeader& header, std::int64_t face) {
  const std::string_view token = cursor.token();
  std::int64_t degree = 0;
  if (parse_integer(token, degree) && degree >= 0) return std::uint64_t(degree);
  double real = 0;
  if (parse_real(token, real) != NumberStatus::malformed)
    fail_at("extra_data", cursor.place(), {"face", face},
            "expected face " + std::to_string(face) + " but found a line of coordinates; the file " +
                "has more vertex lines than the " + std::to_string(header.vertices) + " declared");
  fail_at("malformed_number", cursor.place(), {"face", face},
          "face " + std::to_string(face) + ": vertex count " + quote(token) +
              " is not a non-negative integer");
}

void read_faces(TextCursor& cursor, const OffHeader& header, PolygonMesh& mesh) {
  reserve_bounded(mesh.face_start, header.faces, cursor.bytes_left(), 8);
  reserve_bounded(mesh.face_vertices, header.faces, cursor.bytes_left(), 8, 3);
  for (std::uint64_t f = 0; f < header.faces; ++f) {
    if (!cursor.next_line()) cursor.fail_truncated(f, header.faces, "faces");
    const Element element{"face", std::int64_t(f)};
    const std::uint64_t degree = face_degree(cursor, header, element.index);
    check_face_degree(degree, element.index, cursor.place());
    check_corner_total(mesh.face_vertices.size() + degree, cursor.place());
    for (std::uint64_t k = 0; k < degree; ++k) {
      const std::int64_t value = cursor.integer(element, "vertex index");
      mesh.face_vertices.push_back(
          checked_vertex_index(value, header.vertices, element.index, cursor.place()));
    }
    mesh.face_start.push_back(Index(mesh.face_vertices.size()));
    // Trailing values are a face color, ignored.
  }
}

}  // namespace

Geometry read_off(std::string_view bytes, const ReadOptions& options) {
  TextCursor cursor(bytes);
  const OffHeader header = read_header(cursor, options);
  Geometry geometry;
  read_vertices(cursor, header, geometry.surface);
  read_faces(cursor, header, geometry.surface);
  cursor.expect_end_of_text("declared " + std::to_string(header.vertices) + " vertices and " +
                            std::to_string(header.faces) + " faces");
  require_vertices(geometry.surface.vertex_count(), "OFF");
  return geometry;
}

std::string write_off(const PolygonMesh& mesh) {
  const bool normals = has_vertex_normals(mesh);
  std::string out;
  out.reserve(mesh.vertex_count() * (normals ? 120 : 60) + mesh.face_vertices.size() * 8 + 64);
  out += normals ? "NOFF\n" : "OFF\n";
  append_integer(out, std::int64_t(mesh.vertex_count()));
  out += ' ';
  append_integer(out, std::int64_t(mesh.face_count()));
  out += " 0\n";
  for (std::size_t v = 0; v < mesh.vertex_count(); ++v) {
    append_triple(out, mesh.positions[v]);
    if (normals) {
      out += ' ';
      append_triple(out, mesh.vertex_normals[v]);
    }
    out += '\n';
  }
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    append_integer(out, std::int64_t(mesh.degree(f)));
    for (std::size_t k = 0; k < mesh.degree(f); ++k) {
      out += ' ';
      append_integer(out, mesh.face(f)[k]);
    }
    out += '\n';
  }
  return out;
}

}  // namespace varimesh::io_detail
