// VTK XML UnstructuredGrid (.vtu), ascii data arrays: tetrahedra with their
// subdomain labels as cell data "label". Write only.
#include "mesh/io_detail.h"

namespace varimesh::io_detail {
namespace {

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

void append_cells(std::string& out, const TetMesh& mesh) {
  out += "      <Cells>\n";
  open_array(out, "Int64", "connectivity");
  for (const auto& tet : mesh.tets) {
    for (std::size_t k = 0; k < 4; ++k) {
      if (k > 0) out += ' ';
      append_integer(out, tet[k]);
    }
    out += '\n';
  }
  close_array(out);
  open_array(out, "Int64", "offsets");
  for (std::size_t t = 1; t <= mesh.tets.size(); ++t) {
    append_integer(out, std::int64_t(4 * t));
    out += '\n';
  }
  close_array(out);
  open_array(out, "UInt8", "types");
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) out += std::to_string(kVtkTetra) + '\n';
  close_array(out);
  out += "      </Cells>\n";
}

void append_labels(std::string& out, const TetMesh& mesh) {
  if (mesh.tet_labels.size() != mesh.tets.size() || mesh.tets.empty()) return;
  out += "      <CellData Scalars=\"label\">\n";
  open_array(out, "Int32", "label");
  for (Index label : mesh.tet_labels) {
    append_integer(out, label);
    out += '\n';
  }
  close_array(out);
  out += "      </CellData>\n";
}

}  // namespace

std::string write_vtu(const TetMesh& mesh) {
  std::string out;
  out.reserve(mesh.positions.size() * 64 + mesh.tets.size() * 48 + 1024);
  out += "<?xml version=\"1.0\"?>\n"
         "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt64\">\n"
         "  <UnstructuredGrid>\n";
  out += "    <Piece NumberOfPoints=\"" + std::to_string(mesh.positions.size()) +
         "\" NumberOfCells=\"" + std::to_string(mesh.tets.size()) + "\">\n";
  append_points(out, mesh);
  append_cells(out, mesh);
  append_labels(out, mesh);
  out += "    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n";
  return out;
}

}  // namespace varimesh::io_detail
