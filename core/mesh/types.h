#pragma once
// Plain geometry types. Flat indexed arrays, no behaviour beyond size queries.
#include <array>
#include <cstdint>
#include <vector>

namespace varimesh {

using Point3 = std::array<double, 3>;
using Vector3 = std::array<double, 3>;
using Index = std::int32_t;

struct PointSet {
  std::vector<Point3> positions;
  std::vector<Vector3> normals;  // empty, or one per point

  std::size_t size() const { return positions.size(); }
  bool has_normals() const { return !normals.empty(); }
};

struct TriangleMesh {
  std::vector<Point3> positions;
  std::vector<std::array<Index, 3>> triangles;
  std::vector<Vector3> vertex_normals;  // empty, or one per vertex
  std::vector<Index> face_labels;       // empty, or one per triangle
  std::vector<Index> vertex_labels;     // empty, or one per vertex

  std::size_t vertex_count() const { return positions.size(); }
  std::size_t face_count() const { return triangles.size(); }
};

// Faces of any degree, stored compressed: face f uses
// face_vertices[face_start[f] .. face_start[f+1]).
struct PolygonMesh {
  std::vector<Point3> positions;
  std::vector<Index> face_start{0};
  std::vector<Index> face_vertices;
  std::vector<Vector3> vertex_normals;  // empty, or one per vertex
  std::vector<Index> face_labels;       // empty, or one per face
  std::vector<Index> vertex_labels;     // empty, or one per vertex

  std::size_t vertex_count() const { return positions.size(); }
  std::size_t face_count() const { return face_start.size() - 1; }
  std::size_t degree(std::size_t f) const { return std::size_t(face_start[f + 1] - face_start[f]); }
  const Index* face(std::size_t f) const { return face_vertices.data() + face_start[f]; }
  void add_face(const Index* v, std::size_t n) {
    face_vertices.insert(face_vertices.end(), v, v + n);
    face_start.push_back(Index(face_vertices.size()));
  }
};

struct TetMesh {
  std::vector<Point3> positions;
  std::vector<std::array<Index, 4>> tets;
  std::vector<Index> tet_labels;                      // subdomain per tet, empty or one per tet
  std::vector<std::array<Index, 3>> boundary_facets;  // oriented outward
  std::vector<Index> facet_tags;                      // surface patch per boundary facet
  std::vector<std::array<Index, 2>> feature_edges;    // crease edges
  std::vector<Index> edge_tags;                       // crease id per feature edge

  std::size_t vertex_count() const { return positions.size(); }
};

}  // namespace varimesh
