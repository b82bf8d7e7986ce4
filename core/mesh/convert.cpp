// Conversions between the plain geometry types.
#include "mesh/convert.h"

#include <algorithm>
#include <string>
#include <string_view>

#include "common/error.h"

namespace varimesh {
namespace {

// Faces of a positively oriented tetrahedron (a, b, c, d), each seen from outside.
constexpr std::array<std::array<int, 3>, 4> kOutwardFaces{{{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}}};

// Guards against meshes built by hand with bad indices.
void check_vertex(const TetMesh& mesh, Index v, std::string_view kind, std::size_t element) {
  if (v >= 0 && std::size_t(v) < mesh.positions.size()) return;
  InputError::Location where;
  where.element = std::int64_t(element);
  where.element_kind = std::string(kind);
  throw InputError("index_out_of_range",
                   std::string(kind) + " " + std::to_string(element) + " refers to vertex " +
                       std::to_string(v) + " but the mesh has " +
                       std::to_string(mesh.positions.size()) + " vertices",
                   where);
}

const Point3& position(const TetMesh& mesh, Index v, std::size_t tet) {
  check_vertex(mesh, v, "tetrahedron", tet);
  return mesh.positions[std::size_t(v)];
}

double signed_volume(const TetMesh& mesh, std::size_t t) {
  const auto& tet = mesh.tets[t];
  const Point3& a = position(mesh, tet[0], t);
  const Point3& b = position(mesh, tet[1], t);
  const Point3& c = position(mesh, tet[2], t);
  const Point3& d = position(mesh, tet[3], t);
  const double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  const double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
  const double w[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
  return u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
         u[2] * (v[0] * w[1] - v[1] * w[0]);
}

// A tet facet keyed by its sorted vertices, to find the facets used once.
struct FacetRef {
  std::array<Index, 3> key;
  std::size_t slot;  // 4 * tet + local face
};

std::vector<std::array<Index, 3>> outward_facets(const TetMesh& mesh) {
  std::vector<std::array<Index, 3>> facets(4 * mesh.tets.size());
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    const auto& tet = mesh.tets[t];
    const bool flipped = signed_volume(mesh, t) < 0;
    for (std::size_t f = 0; f < 4; ++f) {
      const auto& local = kOutwardFaces[f];
      facets[4 * t + f] = {tet[std::size_t(local[0])], tet[std::size_t(local[1])], tet[std::size_t(local[2])]};
      if (flipped) std::swap(facets[4 * t + f][1], facets[4 * t + f][2]);
    }
  }
  return facets;
}

std::vector<std::array<Index, 3>> computed_boundary(const TetMesh& mesh) {
  const std::vector<std::array<Index, 3>> facets = outward_facets(mesh);
  std::vector<FacetRef> refs(facets.size());
  for (std::size_t s = 0; s < facets.size(); ++s) {
    refs[s] = {facets[s], s};
    std::sort(refs[s].key.begin(), refs[s].key.end());
  }
  std::sort(refs.begin(), refs.end(), [](const FacetRef& x, const FacetRef& y) {
    return x.key != y.key ? x.key < y.key : x.slot < y.slot;
  });
  std::vector<bool> once(facets.size(), false);
  for (std::size_t i = 0; i < refs.size();) {
    std::size_t j = i + 1;
    while (j < refs.size() && refs[j].key == refs[i].key) ++j;
    if (j - i == 1) once[refs[i].slot] = true;
    i = j;
  }
  std::vector<std::array<Index, 3>> boundary;  // in tet order, for a stable output
  for (std::size_t s = 0; s < facets.size(); ++s)
    if (once[s]) boundary.push_back(facets[s]);
  return boundary;
}

}  // namespace

TriangleMesh triangulate(const PolygonMesh& mesh) {
  TriangleMesh out;
  out.positions = mesh.positions;
  out.vertex_normals = mesh.vertex_normals;
  out.vertex_labels = mesh.vertex_labels;
  const bool labelled = mesh.face_labels.size() == mesh.face_count();
  out.triangles.reserve(mesh.face_vertices.size() >= 2 * mesh.face_count()
                            ? mesh.face_vertices.size() - 2 * mesh.face_count()
                            : 0);
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    const Index* v = mesh.face(f);
    for (std::size_t k = 1; k + 1 < mesh.degree(f); ++k) {
      out.triangles.push_back({v[0], v[k], v[k + 1]});
      if (labelled) out.face_labels.push_back(mesh.face_labels[f]);
    }
  }
  return out;
}

PolygonMesh polygon_mesh_from_faces(const std::vector<Point3>& positions, const std::vector<std::vector<Index>>& faces) {
  PolygonMesh out;
  std::vector<Index> index(positions.size(), -1);
  std::vector<Index> polygon;
  for (const auto& f : faces) {
    if (f.size() < 3) continue;
    polygon.clear();
    for (Index v : f) {
      if (index[v] < 0) {
        index[v] = Index(out.positions.size());
        out.positions.push_back(positions[v]);
      }
      polygon.push_back(index[v]);
    }
    out.add_face(polygon.data(), polygon.size());
  }
  return out;
}

PolygonMesh to_polygon_mesh(const TriangleMesh& mesh) {
  PolygonMesh out;
  out.positions = mesh.positions;
  out.vertex_normals = mesh.vertex_normals;
  out.vertex_labels = mesh.vertex_labels;
  out.face_labels = mesh.face_labels;
  out.face_start.reserve(mesh.triangles.size() + 1);
  out.face_vertices.reserve(3 * mesh.triangles.size());
  for (const auto& t : mesh.triangles) out.add_face(t.data(), 3);
  return out;
}

PointSet to_point_set(const PolygonMesh& mesh) {
  PointSet out;
  out.positions = mesh.positions;
  if (mesh.vertex_normals.size() == mesh.positions.size()) out.normals = mesh.vertex_normals;
  return out;
}

PolygonMesh to_polygon_mesh(const PointSet& points) {
  PolygonMesh out;
  out.positions = points.positions;
  if (points.normals.size() == points.positions.size()) out.vertex_normals = points.normals;
  return out;
}

TetBoundary boundary_facets(const TetMesh& mesh) {
  TetBoundary out;
  if (mesh.boundary_facets.empty()) {
    out.facets = computed_boundary(mesh);
    return out;
  }
  out.facets = mesh.boundary_facets;
  if (mesh.facet_tags.size() == mesh.boundary_facets.size()) out.tags = mesh.facet_tags;
  return out;
}

PolygonMesh boundary_surface(const TetMesh& mesh) {
  const TetBoundary boundary = boundary_facets(mesh);
  // Keep only the vertices the facets use, in their original order.
  std::vector<Index> remap(mesh.positions.size(), -1);
  for (std::size_t f = 0; f < boundary.facets.size(); ++f) {
    for (Index v : boundary.facets[f]) {
      check_vertex(mesh, v, "boundary facet", f);
      remap[std::size_t(v)] = 0;
    }
  }
  PolygonMesh out;
  for (std::size_t v = 0; v < remap.size(); ++v) {
    if (remap[v] < 0) continue;
    remap[v] = Index(out.positions.size());
    out.positions.push_back(mesh.positions[v]);
  }
  out.face_start.reserve(boundary.facets.size() + 1);
  out.face_vertices.reserve(3 * boundary.facets.size());
  for (const auto& facet : boundary.facets) {
    const Index f[3] = {remap[std::size_t(facet[0])], remap[std::size_t(facet[1])],
                        remap[std::size_t(facet[2])]};
    out.add_face(f, 3);
  }
  out.face_labels = boundary.tags;
  return out;
}

}  // namespace varimesh
