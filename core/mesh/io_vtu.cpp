// VTK XML UnstructuredGrid (.vtu), ascii data arrays: the tetrahedra, the
// boundary facets and the feature edges as cells, with cell data "dimension"
// and "label" (subdomain, patch, crease). Write only.
#include "mesh/convert.h"
#include "mesh/io_detail.h"

namespace varimesh::io_detail {
namespace {

constexpr int kVtkLine = 3;
constexpr int kVtkTriangle = 5;
constexpr int kVtkTetra = 10;

void open_array(std::string& out, std::string_view type, std::string_view name, int components = 1) {
  out += "        <DataArray type=\"";
  out += type;
  out += "\" Name=\"";
  out += name;
  out += '"';
  if (components > 1) out += " NumberOfComponents=\"" + std::to_string(components) + '"';
  out += " format=\"ascii\">\n";
}

void close_array(std::string& out) { out += "        </DataArray>\n"; }

void append_points(std::string& out, const TetMesh& mesh) {
  out += "      <Points>\n";
  open_array(out, "Float64", "Points", 3);
  for (const Point3& p : mesh.positions) {
    append_triple(out, p);
    out += '\n';
  }
  close_array(out);
  out += "      </Points>\n";
}

// The cells: the tetrahedra, then the boundary facets (stored, else
// computed), then the feature (crease) edges.
struct Cells {
  const TetMesh& mesh;
  TetBoundary boundary;
  std::size_t count() const { return mesh.tets.size() + boundary.facets.size() + mesh.feature_edges.size(); }
};

template <std::size_t N>
void append_connectivity(std::string& out, const std::vector<std::array<Index, N>>& cells) {
  for (const auto& cell : cells) {
    for (std::size_t k = 0; k < N; ++k) {
      if (k > 0) out += ' ';
      append_integer(out, cell[k]);
    }
    out += '\n';
  }
}

void append_cells(std::string& out, const Cells& cells) {
  const TetMesh& mesh = cells.mesh;
  out += "      <Cells>\n";
  open_array(out, "Int64", "connectivity");
  append_connectivity(out, mesh.tets);
  append_connectivity(out, cells.boundary.facets);
  append_connectivity(out, mesh.feature_edges);
  close_array(out);
  open_array(out, "Int64", "offsets");
  std::int64_t offset = 0;
  auto offsets = [&](std::size_t count, int corners) {
    for (std::size_t c = 0; c < count; ++c) {
      append_integer(out, offset += corners);
      out += '\n';
    }
  };
  offsets(mesh.tets.size(), 4);
  offsets(cells.boundary.facets.size(), 3);
  offsets(mesh.feature_edges.size(), 2);
  close_array(out);
  open_array(out, "UInt8", "types");
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) out += std::to_string(kVtkTetra) + '\n';
  for (std::size_t f = 0; f < cells.boundary.facets.size(); ++f) out += std::to_string(kVtkTriangle) + '\n';
  for (std::size_t e = 0; e < mesh.feature_edges.size(); ++e) out += std::to_string(kVtkLine) + '\n';
  close_array(out);
  out += "      </Cells>\n";
}

// Per cell its dimension (3, 2, 1: to threshold on in a viewer) and its label:
// the subdomain of a tetrahedron, the patch of a boundary facet, the crease of
// a feature edge; -1 where the mesh has none (patch and crease ids start at 0).
void append_cell_data(std::string& out, const Cells& cells) {
  const TetMesh& mesh = cells.mesh;
  out += "      <CellData Scalars=\"label\">\n";
  open_array(out, "UInt8", "dimension");
  for (auto [count, dimension] : {std::pair{mesh.tets.size(), 3}, {cells.boundary.facets.size(), 2}, {mesh.feature_edges.size(), 1}})
    for (std::size_t c = 0; c < count; ++c) out += std::to_string(dimension) + '\n';
  close_array(out);
  open_array(out, "Int32", "label");
  auto labels = [&](const std::vector<Index>& tags, std::size_t count) {
    const bool tagged = tags.size() == count;
    for (std::size_t c = 0; c < count; ++c) {
      append_integer(out, tagged ? tags[c] : -1);
      out += '\n';
    }
  };
  labels(mesh.tet_labels, mesh.tets.size());
  labels(cells.boundary.tags, cells.boundary.facets.size());
  labels(mesh.edge_tags, mesh.feature_edges.size());
  close_array(out);
  out += "      </CellData>\n";
}

}  // namespace

std::string write_vtu(const TetMesh& mesh) {
  const Cells cells{mesh, boundary_facets(mesh)};
  std::string out;
  out.reserve(mesh.positions.size() * 64 + cells.count() * 48 + 1024);
  out += "<?xml version=\"1.0\"?>\n"
         "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt64\">\n"
         "  <UnstructuredGrid>\n";
  out += "    <Piece NumberOfPoints=\"" + std::to_string(mesh.positions.size()) +
         "\" NumberOfCells=\"" + std::to_string(cells.count()) + "\">\n";
  append_points(out, mesh);
  append_cells(out, cells);
  append_cell_data(out, cells);
  out += "    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n";
  return out;
}

}  // namespace varimesh::io_detail
