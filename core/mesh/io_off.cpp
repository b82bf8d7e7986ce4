// OFF (Geomview Object File Format), ASCII: "[C][N]OFF", counts, one vertex per
// line, then one face per line as "n i0 .. in-1 [color]". Colors are ignored.
#include <cmath>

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
    mesh.positions.push_back(cursor.triple(element, "coordinate"));
    if (header.normals) mesh.vertex_normals.push_back(cursor.triple(element, "normal component"));
    // Whatever follows (colors, texture coordinates) is ignored.
  }
}

// A line of real numbers, not all integers: a vertex, not a face.
bool looks_like_vertex_line(std::string_view line) {
  TextCursor cursor(line);
  cursor.next_line();
  bool fractional = false;
  for (std::string_view t = cursor.token(); !t.empty(); t = cursor.token()) {
    double value = 0;
    if (parse_real(t, value) != NumberStatus::ok) return false;
    fractional = fractional || value != std::floor(value);
  }
  return fractional;
}

void read_face(TextCursor& cursor, const OffHeader& header, std::int64_t f, PolygonMesh& mesh) {
  const Element element{"face", f};
  const std::uint64_t degree = cursor.count(element, "vertex count");
  check_face_degree(degree, element, cursor.place());
  for (std::uint64_t k = 0; k < degree; ++k) {  // a short line stops this loop
    const std::int64_t value = cursor.integer(element, "vertex index");
    mesh.face_vertices.push_back(checked_vertex_index(value, header.vertices, f, cursor.place()));
  }
  check_corner_total(mesh.face_vertices.size(), cursor.place());
  mesh.face_start.push_back(Index(mesh.face_vertices.size()));
  // Trailing values are a face color, ignored.
}

void read_faces(TextCursor& cursor, const OffHeader& header, PolygonMesh& mesh) {
  reserve_bounded(mesh.face_start, header.faces, cursor.bytes_left(), 8);
  reserve_bounded(mesh.face_vertices, header.faces, cursor.bytes_left(), 8, 3);
  for (std::uint64_t f = 0; f < header.faces; ++f) {
    if (!cursor.next_line()) cursor.fail_truncated(f, header.faces, "faces");
    if (f > 0) {
      read_face(cursor, header, std::int64_t(f), mesh);
      continue;
    }
    // A bad first face that reads like coordinates is more likely a surplus vertex line.
    try {
      read_face(cursor, header, 0, mesh);
    } catch (const InputError&) {
      if (!looks_like_vertex_line(cursor.current_line())) throw;
      fail_at("extra_data", cursor.place(), {"face", 0},
              "expected face 0 but found a line of coordinates; the file has more vertex lines "
              "than the " + std::to_string(header.vertices) + " declared");
    }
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
