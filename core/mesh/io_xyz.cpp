// Point sets as text: XYZ ("x y z" per line) and PWN ("x y z nx ny nz").
// '#' starts a comment. Every line must have the column count of the first.
#include "mesh/io_detail.h"

namespace varimesh::io_detail {
namespace {

std::size_t columns_of_current_line(const TextCursor& cursor) {
  TextCursor copy = cursor;
  std::size_t columns = 0;
  while (!copy.token().empty()) ++columns;
  return columns;
}

// 3 or 6 for XYZ, 6 for PWN; anything else is reported on the first point.
bool first_line_has_normals(TextCursor& cursor, bool require_normals) {
  const std::size_t columns = columns_of_current_line(cursor);
  const Element point{"point", 0};
  if (columns == 6) return true;
  if (columns == 3 && !require_normals) return false;
  const std::string expected = require_normals ? "6 values (x y z nx ny nz)"
                                               : "3 values (x y z) or 6 (x y z nx ny nz)";
  const std::size_t minimum = require_normals ? 6 : 3;
  fail_at(columns < minimum ? "malformed_number" : "extra_data", cursor.place(), point,
          "point 0 has " + std::to_string(columns) + " values; expected " + expected);
}

}  // namespace

Geometry read_xyz(std::string_view bytes, bool require_normals, const ReadOptions& options) {
  TextCursor cursor(bytes);
  const std::string_view format = require_normals ? "PWN" : "XYZ";
  if (!cursor.next_line()) require_vertices(0, format);
  const bool normals = first_line_has_normals(cursor, require_normals);
  const std::string_view layout =
      normals ? "the 6 columns of the first line" : "the 3 columns of the first line";

  Geometry geometry;
  PolygonMesh& points = geometry.surface;
  do {
    check_count(points.positions.size() + 1, options.max_vertices, "points", cursor.place());
    const Element element{"point", std::int64_t(points.positions.size())};
    points.positions.push_back(cursor.triple(element, "coordinate"));
    if (normals) points.vertex_normals.push_back(cursor.triple(element, "normal component"));
    cursor.expect_line_end(element, layout);
  } while (cursor.next_line());
  return geometry;
}

std::string write_xyz(const PolygonMesh& mesh, bool with_normals) {
  std::string out;
  out.reserve(mesh.vertex_count() * (with_normals ? 120 : 60));
  for (std::size_t v = 0; v < mesh.vertex_count(); ++v) {
    append_triple(out, mesh.positions[v]);
    if (with_normals) {
      out += ' ';
      append_triple(out, mesh.vertex_normals[v]);
    }
    out += '\n';
  }
  return out;
}

}  // namespace varimesh::io_detail
