// medit / INRIA ".mesh" (ascii): a stream of sections "Keyword count records...".
// Vertices, Tetrahedra (tet labels), Triangles (boundary facets + patch tags) and
// Edges (feature edges + tags) are read; other known sections are skipped.
#include <array>

#include "mesh/convert.h"
#include "mesh/io_detail.h"

namespace varimesh::io_detail {
namespace {

// Sections we do not keep, with the number of values per record.
struct SkippedSection {
  std::string_view keyword;
  std::size_t values;
};
constexpr SkippedSection kSkipped[] = {
    {"Corners", 1},          {"RequiredVertices", 1},   {"Ridges", 1},
    {"RequiredEdges", 1},    {"RequiredTriangles", 1},  {"RequiredQuadrilaterals", 1},
    {"RequiredTetrahedra", 1}, {"Quadrilaterals", 5},   {"Pyramids", 6},
    {"Prisms", 7},           {"Hexahedra", 9},          {"Normals", 3},
    {"Tangents", 3},         {"NormalAtVertices", 2},   {"TangentAtVertices", 2},
    {"NormalAtTriangleVertices", 3}, {"TangentAtEdgeVertices", 3},
};

class MeditReader {
 public:
  MeditReader(std::string_view bytes, const ReadOptions& options) : cursor_(bytes), options_(options) {
    cursor_.values_span_lines(true);
  }

  Geometry read() {
    header();
    for (std::string_view keyword = cursor_.token_any_line(); !keyword.empty();
         keyword = cursor_.token_any_line()) {
      if (keyword == "End") {
        cursor_.expect_end_of_text("'End' keyword");
        break;
      }
      section(keyword);
    }
    require_vertices(mesh_.vertex_count(), "medit");
    return geometry();
  }

 private:
  void header() {
    expect_keyword("MeshVersionFormatted");
    cursor_.integer({}, "mesh version");
    expect_keyword("Dimension");
    if (cursor_.integer({}, "dimension") != 3)
      fail_at("malformed_header", cursor_.place(), {}, "only 3-dimensional medit meshes are supported");
  }

  void expect_keyword(std::string_view keyword) {
    const std::string_view t = cursor_.token_any_line();
    if (t != keyword)
      fail_at("malformed_header", cursor_.place(), {},
              "expected '" + std::string(keyword) + "', found " +
                  (t.empty() ? std::string("the end of the file") : quote(t)));
  }

  void section(std::string_view keyword) {
    if (keyword == "Vertices") return vertices();
    if (keyword == "Tetrahedra") return cells<4>("tetrahedron", mesh_.tets, mesh_.tet_labels);
    if (keyword == "Triangles") return cells<3>("triangle", mesh_.boundary_facets, mesh_.facet_tags);
    if (keyword == "Edges") return cells<2>("edge", mesh_.feature_edges, mesh_.edge_tags);
    for (const SkippedSection& s : kSkipped)
      if (keyword == s.keyword) return skip(s);
    double number = 0;
    if (parse_real(keyword, number) != NumberStatus::malformed)
      fail_at("extra_data", cursor_.place(), {},
              "found the number " + quote(keyword) +
                  " where a section keyword was expected; the previous section holds more " +
                  "records than it declares");
    fail_at("malformed_syntax", cursor_.place(), {}, "unknown medit section " + quote(keyword));
  }

  std::uint64_t section_count(std::string_view what, std::size_t limit) {
    const std::uint64_t count = cursor_.count({}, "number of " + std::string(what));
    check_count(count, limit, what, cursor_.place());
    return count;
  }

  void vertices() {
    if (!mesh_.positions.empty())
      fail_at("malformed_syntax", cursor_.place(), {}, "a second 'Vertices' section");
    const std::uint64_t count = section_count("vertices", options_.max_vertices);
    reserve_bounded(mesh_.positions, count, cursor_.bytes_left(), 8);
    for (std::uint64_t v = 0; v < count; ++v) {
      const Element element{"vertex", std::int64_t(v)};
      mesh_.positions.push_back(cursor_.triple(element, "coordinate"));
      cursor_.integer(element, "reference");  // vertex references are not kept
    }
  }

  // A section of cells with N vertex indices and a reference (label / tag) each.
  template <std::size_t N>
  void cells(std::string_view kind, std::vector<std::array<Index, N>>& out, std::vector<Index>& refs) {
    const std::uint64_t count = section_count(std::string(kind) + " records", options_.max_faces);
    reserve_bounded(out, count, cursor_.bytes_left(), 2 * (N + 1));
    reserve_bounded(refs, count, cursor_.bytes_left(), 2 * (N + 1));
    for (std::uint64_t i = 0; i < count; ++i) {
      const Element element{kind, std::int64_t(out.size())};
      std::array<Index, N> cell;
      for (Index& v : cell) v = vertex_index(element);
      out.push_back(cell);
      refs.push_back(checked_label(cursor_.integer(element, "reference"), cursor_.place(), element,
                                   "reference"));
    }
  }

  // 1-based in the file.
  Index vertex_index(Element element) {
    const std::int64_t value = cursor_.integer(element, "vertex index");
    const std::size_t count = mesh_.positions.size();
    if (value < 0)
      fail_at("negative_index", cursor_.place(), element,
              describe(element) + " has a negative vertex index " + std::to_string(value));
    if (value == 0)
      fail_at("index_out_of_range", cursor_.place(), element,
              describe(element) + " refers to vertex 0; medit indices start at 1");
    if (std::uint64_t(value) > count) fail_index_out_of_range(element, value, count, cursor_.place());
    return Index(value - 1);
  }

  void skip(const SkippedSection& s) {
    const std::uint64_t count = cursor_.count({}, "number of records");
    for (std::uint64_t i = 0; i < count; ++i)
      for (std::size_t k = 0; k < s.values; ++k)
        if (cursor_.token_any_line().empty())
          cursor_.fail_truncated(i, count, std::string(s.keyword) + " records");
  }

  Geometry geometry() {
    Geometry g;
    if (!mesh_.tets.empty()) {
      g.surface = boundary_surface(mesh_);
      g.volume = std::move(mesh_);
      return g;
    }
    // No tetrahedra: a surface (triangles) or a point set.
    g.surface.positions = std::move(mesh_.positions);
    for (const auto& facet : mesh_.boundary_facets) g.surface.add_face(facet.data(), 3);
    g.surface.face_labels = std::move(mesh_.facet_tags);
    return g;
  }

  TextCursor cursor_;
  const ReadOptions& options_;
  TetMesh mesh_;
};

void append_section_header(std::string& out, std::string_view keyword, std::size_t count) {
  out += keyword;
  out += '\n';
  append_integer(out, std::int64_t(count));
  out += '\n';
}

// Cells with 1-based indices and a reference (0 where the mesh has none).
template <std::size_t N>
void append_cells(std::string& out, std::string_view keyword,
                  const std::vector<std::array<Index, N>>& cells, const std::vector<Index>& refs) {
  if (cells.empty()) return;
  append_section_header(out, keyword, cells.size());
  const bool has_refs = refs.size() == cells.size();
  for (std::size_t i = 0; i < cells.size(); ++i) {
    for (Index v : cells[i]) {
      append_integer(out, std::int64_t(v) + 1);
      out += ' ';
    }
    append_integer(out, has_refs ? refs[i] : 0);
    out += '\n';
  }
}

}  // namespace

Geometry read_medit(std::string_view bytes, const ReadOptions& options) {
  return MeditReader(bytes, options).read();
}

std::string write_medit(const TetMesh& mesh) {
  std::string out = "MeshVersionFormatted 2\nDimension 3\n";
  out.reserve(mesh.positions.size() * 64 + mesh.tets.size() * 40 + mesh.boundary_facets.size() * 32);
  append_section_header(out, "Vertices", mesh.positions.size());
  for (const Point3& p : mesh.positions) {
    append_triple(out, p);
    out += " 0\n";
  }
  append_cells(out, "Triangles", mesh.boundary_facets, mesh.facet_tags);
  append_cells(out, "Tetrahedra", mesh.tets, mesh.tet_labels);
  append_cells(out, "Edges", mesh.feature_edges, mesh.edge_tags);
  return out + "End\n";
}

}  // namespace varimesh::io_detail
