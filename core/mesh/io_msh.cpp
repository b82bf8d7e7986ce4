// Gmsh MSH 4.1 ascii of a tetrahedral mesh. Each subdomain label becomes a
// volume entity, each boundary patch tag a surface entity and each crease tag
// of the feature edges a curve entity, each with a physical group named
// "subdomain_<label>" / "patch_<tag>" / "crease_<tag>" (Gmsh tags must be
// positive, so the original ids travel in the names). Write only.
#include <map>

#include "mesh/convert.h"
#include "mesh/io_detail.h"

namespace varimesh::io_detail {
namespace {

constexpr int kGmshLine = 1;
constexpr int kGmshTriangle = 2;
constexpr int kGmshTetrahedron = 4;

// One Gmsh entity: the cells with one label, and their bounding box.
struct Entity {
  Index id = 0;                    // label or patch tag in our mesh
  std::vector<std::size_t> cells;  // indices into the tet / triangle list
  Point3 min{0, 0, 0}, max{0, 0, 0};
};

// Groups cells by label (all in one group with id 0 when there are no labels).
// `at_least_one`: Gmsh needs a volume entity to hold the nodes even without tets.
template <class Cell>
std::vector<Entity> group(const std::vector<Cell>& cells, const std::vector<Index>& labels,
                          const std::vector<Point3>& positions, bool at_least_one) {
  std::map<Index, Entity> by_id;
  const bool labelled = labels.size() == cells.size();
  for (std::size_t c = 0; c < cells.size(); ++c) by_id[labelled ? labels[c] : 0].cells.push_back(c);
  if (by_id.empty() && at_least_one) by_id[0];
  std::vector<Entity> entities;
  for (auto& [id, entity] : by_id) {
    entity.id = id;
    bool first = true;
    for (std::size_t c : entity.cells) {
      for (Index v : cells[c]) {
        const Point3& p = positions[std::size_t(v)];
        for (int k = 0; k < 3; ++k) {
          entity.min[k] = first ? p[k] : std::min(entity.min[k], p[k]);
          entity.max[k] = first ? p[k] : std::max(entity.max[k], p[k]);
        }
        first = false;
      }
    }
    entities.push_back(std::move(entity));
  }
  return entities;
}

void line(std::string& out, std::initializer_list<std::int64_t> values) {
  bool first = true;
  for (std::int64_t v : values) {
    if (!first) out += ' ';
    append_integer(out, v);
    first = false;
  }
  out += '\n';
}

void append_physical_names(std::string& out, const std::vector<Entity>& curves, const std::vector<Entity>& surfaces,
                           const std::vector<Entity>& volumes) {
  out += "$PhysicalNames\n";
  append_integer(out, std::int64_t(curves.size() + surfaces.size() + volumes.size()));
  out += '\n';
  for (std::size_t i = 0; i < curves.size(); ++i)
    out += "1 " + std::to_string(i + 1) + " \"crease_" + std::to_string(curves[i].id) + "\"\n";
  for (std::size_t i = 0; i < surfaces.size(); ++i)
    out += "2 " + std::to_string(i + 1) + " \"patch_" + std::to_string(surfaces[i].id) + "\"\n";
  for (std::size_t i = 0; i < volumes.size(); ++i)
    out += "3 " + std::to_string(i + 1) + " \"subdomain_" + std::to_string(volumes[i].id) + "\"\n";
  out += "$EndPhysicalNames\n";
}

// "tag minX minY minZ maxX maxY maxZ 1 physicalTag 0": one physical group, no
// bounding entities (the same layout for curves, surfaces and volumes).
void append_entity(std::string& out, std::size_t tag, const Entity& e) {
  append_integer(out, std::int64_t(tag));
  out += ' ';
  append_triple(out, e.min);
  out += ' ';
  append_triple(out, e.max);
  out += " 1 " + std::to_string(tag) + " 0\n";
}

void append_entities(std::string& out, const std::vector<Entity>& curves, const std::vector<Entity>& surfaces,
                     const std::vector<Entity>& volumes) {
  out += "$Entities\n";
  line(out, {0, std::int64_t(curves.size()), std::int64_t(surfaces.size()), std::int64_t(volumes.size())});
  for (std::size_t i = 0; i < curves.size(); ++i) append_entity(out, i + 1, curves[i]);
  for (std::size_t i = 0; i < surfaces.size(); ++i) append_entity(out, i + 1, surfaces[i]);
  for (std::size_t i = 0; i < volumes.size(); ++i) append_entity(out, i + 1, volumes[i]);
  out += "$EndEntities\n";
}

// All nodes in one block, classified on the first volume entity.
void append_nodes(std::string& out, const std::vector<Point3>& positions) {
  const auto n = std::int64_t(positions.size());
  out += "$Nodes\n";
  line(out, {1, n, n > 0 ? 1 : 0, n});
  line(out, {3, 1, 0, n});
  for (std::int64_t tag = 1; tag <= n; ++tag) line(out, {tag});
  for (const Point3& p : positions) {
    append_triple(out, p);
    out += '\n';
  }
  out += "$EndNodes\n";
}

template <class Cell>
void append_element_blocks(std::string& out, int dimension, int type, const std::vector<Entity>& entities,
                           const std::vector<Cell>& cells, std::int64_t& next_tag) {
  for (std::size_t i = 0; i < entities.size(); ++i) {
    line(out, {dimension, std::int64_t(i + 1), type, std::int64_t(entities[i].cells.size())});
    for (std::size_t c : entities[i].cells) {
      append_integer(out, next_tag++);
      for (Index v : cells[c]) {
        out += ' ';
        append_integer(out, std::int64_t(v) + 1);
      }
      out += '\n';
    }
  }
}

}  // namespace

std::string write_msh(const TetMesh& mesh) {
  const TetBoundary boundary = boundary_facets(mesh);
  const std::vector<std::array<Index, 3>>& triangles = boundary.facets;
  const std::vector<Entity> surfaces = group(triangles, boundary.tags, mesh.positions, false);
  const std::vector<Entity> volumes = group(mesh.tets, mesh.tet_labels, mesh.positions, true);
  const std::vector<Entity> curves = group(mesh.feature_edges, mesh.edge_tags, mesh.positions, false);
  std::string out = "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n";
  out.reserve(mesh.positions.size() * 64 + mesh.tets.size() * 48 + triangles.size() * 40);
  append_physical_names(out, curves, surfaces, volumes);
  append_entities(out, curves, surfaces, volumes);
  append_nodes(out, mesh.positions);

  const auto elements = std::int64_t(mesh.feature_edges.size() + triangles.size() + mesh.tets.size());
  out += "$Elements\n";
  line(out, {std::int64_t(curves.size() + surfaces.size() + volumes.size()), elements, elements > 0 ? 1 : 0, elements});
  std::int64_t next_tag = 1;
  append_element_blocks(out, 1, kGmshLine, curves, mesh.feature_edges, next_tag);
  append_element_blocks(out, 2, kGmshTriangle, surfaces, triangles, next_tag);
  append_element_blocks(out, 3, kGmshTetrahedron, volumes, mesh.tets, next_tag);
  out += "$EndElements\n";
  return out;
}

}  // namespace varimesh::io_detail
