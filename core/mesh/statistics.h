#pragma once
// Quality statistics reported by every job.
#include <array>
#include <optional>
#include <vector>

#include "common/progress.h"
#include "mesh/types.h"

namespace varimesh {

struct Histogram {
  double low = 0, high = 0;        // range covered by the bins
  std::vector<std::size_t> counts; // equal-width bins over [low, high]
};

struct SurfaceStatistics {
  std::size_t vertices = 0;        // vertices used by faces (all vertices for point sets)
  std::size_t unused_vertices = 0;
  std::size_t faces = 0;
  std::size_t edges = 0;
  std::size_t triangles = 0, quads = 0, other_polygons = 0;
  std::size_t connected_components = 0;
  std::size_t boundary_edges = 0;
  std::size_t boundary_loops = 0;
  long euler_characteristic = 0;
  std::optional<long> genus;       // set when the mesh is a manifold and oriented
  // closed: no boundary edge. manifold: no edge with more than 2 faces and one
  // fan of faces around every vertex. oriented: no edge used twice in the same
  // direction (edges with more than 2 faces are not judged).
  bool closed = false, manifold = false, oriented = false;
  std::optional<std::size_t> self_intersections;  // pairs of intersecting faces, when computed
  Point3 bbox_min{0, 0, 0}, bbox_max{0, 0, 0};
  double bbox_diagonal = 0;
  double area = 0;
  std::optional<double> volume;    // signed volume, set when closed and oriented
  // Triangles (faces are fan-triangulated for these): smallest angle in degrees,
  // and aspect ratio = longest edge / (2 sqrt(3) inradius), 1 for equilateral.
  // A triangle without area has min angle 0 and counts in the last aspect-ratio
  // bin, but is left out of max/mean_aspect_ratio so that they stay finite.
  double min_angle = 0, max_angle = 0, mean_min_angle = 0;
  Histogram min_angle_histogram;    // [0, 60] degrees, 12 bins
  double max_aspect_ratio = 0, mean_aspect_ratio = 0;
  Histogram aspect_ratio_histogram; // [1, 10] in 9 bins, the last also counts > 10
};

// Against a bound on triangles' smallest angle (a mesher's facet-angle
// criterion): the smallest angle of any triangle, in degrees (180 for no
// triangle), and how many triangles have an angle under the bound.
struct AngleBoundReport {
  double min_angle = 180;
  std::size_t under_bound = 0;
};
AngleBoundReport angles_against_bound(const TriangleMesh& mesh, double bound_degrees);

struct StatisticsOptions {
  bool self_intersections = true;
};

SurfaceStatistics surface_statistics(const PolygonMesh& mesh, const StatisticsOptions& options,
                                     Progress& progress);

// Number of pairs of faces that intersect other than along their shared
// vertices or edge, by exact predicates. Polls progress for cancellation.
std::size_t count_self_intersections(const TriangleMesh& mesh, Progress& progress);

struct TetStatistics {
  std::size_t vertices = 0, tetrahedra = 0, boundary_facets = 0;
  double min_dihedral = 0, max_dihedral = 0, mean_dihedral = 0;
  Histogram dihedral_histogram;    // [0, 180] degrees, 18 bins
  std::size_t dihedral_below_5 = 0, dihedral_below_10 = 0, dihedral_below_15 = 0;  // tets
  // radius ratio = 3 inradius / circumradius, 1 for the regular tetrahedron
  double min_radius_ratio = 0, mean_radius_ratio = 0;
  Histogram radius_ratio_histogram; // [0, 1], 10 bins
  std::size_t inverted_tetrahedra = 0;  // negative signed volume
  double volume = 0;                    // sum of the unsigned tetrahedron volumes
  double mean_edge_length = 0;          // over the six edges of every tetrahedron
  double max_edge_length = 0;
};

TetStatistics tet_statistics(const TetMesh& mesh, Progress& progress);

// The smallest and largest of a tetrahedron's six dihedral angles, in degrees.
std::array<double, 2> dihedral_range(const Point3& a, const Point3& b, const Point3& c, const Point3& d);

}  // namespace varimesh
