#pragma once
// Structural checks of a polygon mesh. Each finding names the element.
#include <string>
#include <vector>

#include "mesh/types.h"

namespace varimesh {

struct Finding {
  std::string code;          // "repeated_vertex", "zero_area_face", "non_manifold_edge",
                             // "non_manifold_vertex", "inconsistent_orientation", "unused_vertex"
  std::string element_kind;  // "face", "edge", "vertex"
  Index element = -1;        // face or vertex index; for edges the first face seen on it
  std::string message;       // a sentence naming the element and what is wrong
};

struct ValidationReport {
  std::vector<Finding> findings;  // the first `max_findings` of each code, in element order
  std::size_t repeated_vertex_faces = 0;
  std::size_t zero_area_faces = 0;
  std::size_t non_manifold_edges = 0;
  std::size_t non_manifold_vertices = 0;
  std::size_t orientation_conflicts = 0;  // edges used twice in the same direction
  std::size_t unused_vertices = 0;
  bool ok() const {
    return repeated_vertex_faces + zero_area_faces + non_manifold_edges + non_manifold_vertices +
               orientation_conflicts == 0;
  }
};

ValidationReport validate(const PolygonMesh& mesh, std::size_t max_findings = 20);

// Throws InputError for the first finding of the given kinds: used by jobs that
// need a clean manifold (e.g. require_manifold throws on non-manifold edges/vertices).
void require_no_degenerate_faces(const ValidationReport& report);
void require_manifold(const ValidationReport& report);
void require_oriented(const ValidationReport& report);

// Whether a mesh is a closed, consistently oriented 2-manifold: every
// directed edge once with its reverse once, and the faces around each used
// vertex one fan. False for a mesh without faces. Cheaper than validate().
bool is_closed_manifold(const PolygonMesh& mesh);

// Coordinates must lie within ±kMaxCoordinate: the algorithms square and cube
// lengths (areas, volumes, covariances), and L2 energies reach the fourth
// power; 1e30 keeps all of them far inside the double range.
// Throws InputError("coordinate_out_of_range") naming the first vertex beyond.
inline constexpr double kMaxCoordinate = 1e30;
void require_coordinates_in_range(const std::vector<Point3>& positions);

}  // namespace varimesh
