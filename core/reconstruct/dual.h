#pragma once
// Closed-form quantities of the Voronoi diagram dual to a Delaunay
// tetrahedralization, through its circumcentric decomposition: each tetrahedron
// splits into 24 signed sub-tetrahedra (vertex, edge midpoint, face circumcentre,
// tetrahedron circumcentre); those of a vertex sum to its Voronoi cell, and the
// triangles (edge midpoint, face circumcentre, tetrahedron circumcentre) around
// an edge sum to its dual Voronoi face. Signs make the sums exact even where a
// circumcentre falls outside its tetrahedron.
#include <vector>

#include "reconstruct/tet_complex.h"

namespace varimesh::reconstruct {

// Moments of the Voronoi cells of vertices [0, count).
std::vector<CellMoments> voronoi_cell_moments(const TetComplex& complex, std::size_t count);

struct EdgeGraph {
  std::vector<std::array<Index, 2>> edges;  // a < b
  std::vector<double> dual_area;            // |e*|: area of the dual Voronoi face (truncated at the hull)
  std::vector<double> length;               // |e|
  std::vector<double> vertex_volume;        // a quarter of the incident tetrahedra's volume
};

EdgeGraph edge_graph(const TetComplex& complex);

}  // namespace varimesh::reconstruct
