// Wavefront OBJ: "v", "vn" and "f" statements. Face corners are "v", "v/vt",
// "v//vn" or "v/vt/vn", 1-based, or negative for "relative to the last one".
// Other statements (vt, o, g, s, usemtl, l, ...) are ignored.
#include "mesh/io_detail.h"

namespace varimesh::io_detail {
namespace {

// The largest positive index a face used. OBJ readers commonly accept references
// to vertices defined further down, so positive indices are checked at the end.
struct LargestReference {
  std::int64_t index = -1;  // 0-based
  std::int64_t face = -1;
  std::int64_t line = 0;

  void update(std::int64_t value, std::int64_t f, std::int64_t l) {
    if (value > index) *this = {value, f, l};
  }
  void check(std::size_t count, std::string_view noun, std::string_view plural) const {
    if (index >= std::int64_t(count))
      fail_index_out_of_range({"face", face}, index + 1, count, Place::at_line(line), noun, plural);
  }
};

// One of the "v" or "vn" index lists, with its count so far for relative indices.
struct IndexSpace {
  std::string_view noun;    // "vertex", "normal"
  std::string_view plural;  // "vertices", "normals"
  std::size_t defined = 0;  // defined before the current line
  LargestReference largest;
};

class ObjReader {
 public:
  ObjReader(std::string_view bytes, const ReadOptions& options)
      : cursor_(bytes), options_(options) {}

  Geometry read() {
    while (cursor_.next_line()) statement(cursor_.token());
    vertices_.defined = mesh_.positions.size();
    normals_.defined = normals_in_file_.size();
    vertices_.largest.check(vertices_.defined, vertices_.noun, vertices_.plural);
    require_vertices(mesh_.vertex_count(), "OBJ");
    assign_normals();
    Geometry geometry;
    geometry.surface = std::move(mesh_);
    return geometry;
  }

 private:
  void statement(std::string_view keyword) {
    if (keyword == "v") {
      check_count(mesh_.positions.size() + 1, options_.max_vertices, "vertices", cursor_.place());
      const Element vertex{"vertex", std::int64_t(mesh_.positions.size())};
      mesh_.positions.push_back(cursor_.triple(vertex, "coordinate"));  // "w" or colors ignored
    } else if (keyword == "vn") {
      check_count(normals_in_file_.size() + 1, options_.max_vertices, "normals", cursor_.place());
      const Element normal{"normal", std::int64_t(normals_in_file_.size())};
      normals_in_file_.push_back(cursor_.triple(normal, "component"));
    } else if (keyword == "f") {
      face();
    }
  }

  void face() {
    const std::int64_t f = std::int64_t(mesh_.face_count());
    check_count(std::uint64_t(f) + 1, options_.max_faces, "faces", cursor_.place());
    vertices_.defined = mesh_.positions.size();
    normals_.defined = normals_in_file_.size();
    std::size_t degree = 0;
    for (std::string_view corner = cursor_.token(); !corner.empty(); corner = cursor_.token()) {
      check_corner_total(mesh_.face_vertices.size() + 1, cursor_.place());
      this->corner(corner, f);
      ++degree;
    }
    check_face_degree(degree, {"face", f}, cursor_.place());
    mesh_.face_start.push_back(Index(mesh_.face_vertices.size()));
  }

  // "v", "v/vt", "v//vn" or "v/vt/vn".
  void corner(std::string_view token, std::int64_t f) {
    const std::size_t slash = token.find('/');
    mesh_.face_vertices.push_back(resolve(token.substr(0, slash), vertices_, f));
    Index normal = -1;
    if (slash != std::string_view::npos) {
      const std::size_t second = token.find('/', slash + 1);
      if (second != std::string_view::npos && second + 1 < token.size())
        normal = resolve(token.substr(second + 1), normals_, f);
    }
    corner_normals_.push_back(normal);
  }

  Index resolve(std::string_view token, IndexSpace& space, std::int64_t f) {
    std::int64_t value = 0;
    if (!parse_integer(token, value))
      fail_at("malformed_number", cursor_.place(), {"face", f},
              "face " + std::to_string(f) + ": " + std::string(space.noun) + " index " +
                  quote(token) + " is not an integer");
    if (value == 0)
      fail_at("index_out_of_range", cursor_.place(), {"face", f},
              "face " + std::to_string(f) + " uses " + std::string(space.noun) +
                  " index 0; OBJ indices start at 1");
    if (value > 0) {
      space.largest.update(value - 1, f, cursor_.line());
      return Index(std::min<std::int64_t>(value - 1, std::int64_t(kMaxIndexable)));
    }
    const std::int64_t resolved = std::int64_t(space.defined) + value;
    if (resolved < 0)
      fail_at("index_out_of_range", cursor_.place(), {"face", f},
              "face " + std::to_string(f) + " uses relative " + std::string(space.noun) +
                  " index " + std::to_string(value) + " but only " +
                  std::to_string(space.defined) + " " + std::string(space.plural) +
                  " precede it");
    return Index(resolved);
  }

  // Per-vertex normals when every face corner names one and each vertex always
  // gets the same vector; otherwise they are dropped. A file without faces maps
  // its "vn" lines one to one when the counts agree.
  void assign_normals() {
    if (normals_in_file_.empty()) return;
    if (mesh_.face_count() == 0) {
      if (normals_in_file_.size() == mesh_.vertex_count())
        mesh_.vertex_normals = std::move(normals_in_file_);
      return;
    }
    if (std::find(corner_normals_.begin(), corner_normals_.end(), -1) != corner_normals_.end())
      return;
    normals_.largest.check(normals_in_file_.size(), normals_.noun, normals_.plural);
    std::vector<Index> chosen(mesh_.vertex_count(), -1);
    for (std::size_t c = 0; c < corner_normals_.size(); ++c) {
      Index& slot = chosen[std::size_t(mesh_.face_vertices[c])];
      const Index n = corner_normals_[c];
      if (slot >= 0 && slot != n && normals_in_file_[std::size_t(slot)] != normals_in_file_[std::size_t(n)])
        return;  // one vertex, two different normals
      slot = n;
    }
    mesh_.vertex_normals.assign(mesh_.vertex_count(), Vector3{0, 0, 0});
    for (std::size_t v = 0; v < chosen.size(); ++v)
      if (chosen[v] >= 0) mesh_.vertex_normals[v] = normals_in_file_[std::size_t(chosen[v])];
  }

  TextCursor cursor_;
  const ReadOptions& options_;
  PolygonMesh mesh_;
  std::vector<Vector3> normals_in_file_;
  std::vector<Index> corner_normals_;  // per face corner: its "vn" index or -1
  IndexSpace vertices_{"vertex", "vertices", 0, {}};
  IndexSpace normals_{"normal", "normals", 0, {}};
};

}  // namespace

Geometry read_obj(std::string_view bytes, const ReadOptions& options) {
  return ObjReader(bytes, options).read();
}

std::string write_obj(const PolygonMesh& mesh) {
  const bool normals = has_vertex_normals(mesh);
  std::string out;
  out.reserve(mesh.vertex_count() * (normals ? 120 : 60) + mesh.face_vertices.size() * 16 + 64);
  for (const Point3& p : mesh.positions) {
    out += "v ";
    append_triple(out, p);
    out += '\n';
  }
  if (normals) {
    for (const Vector3& n : mesh.vertex_normals) {
      out += "vn ";
      append_triple(out, n);
      out += '\n';
    }
  }
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    out += 'f';
    for (std::size_t k = 0; k < mesh.degree(f); ++k) {
      const std::int64_t index = std::int64_t(mesh.face(f)[k]) + 1;
      out += ' ';
      append_integer(out, index);
      if (normals) {
        out += "//";
        append_integer(out, index);
      }
    }
    out += '\n';
  }
  return out;
}

}  // namespace varimesh::io_detail
