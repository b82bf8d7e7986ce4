#pragma once
// Job kind `tetmesh`: isotropic tetrahedral meshing of the volume bounded by a
// piecewise smooth surface (section 2.5, Algorithm 1):
//   1. the input as a complex of corners, creases and patches (features.h);
//   2. an initial Delaunay mesh of feature vertices, box corners and crease
//      and patch samples, refined once with doubled (looser) criteria;
//   3. while batched Delaunay refinement inserts Steiner points: Natural-ODT
//      optimisation passes; the final passes' moves that broke a criterion
//      are rolled back;
//   4. sliver perturbation;
//   5. the restricted tetrahedra, with boundary facets tagged by patch and
//      crease edges by crease.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/progress.h"
#include "mesh/types.h"
#include "tetmesh/features.h"
#include "tetmesh/sizing.h"

namespace varimesh::tetmesh {

// How `size` bounds a boundary facet and a tetrahedron. `edge`, the
// reference's sizing: every edge at most the size. `radius`, CGAL Mesh_3's
// facet_size and cell_size: a facet's surface Delaunay ball and a
// tetrahedron's circumsphere no wider than those of the equilateral triangle
// and the regular tetrahedron of edge `size` (size/√3 and size·√6/4), so that
// well-shaped elements may have edges up to about the size and longer ones
// where the shape allows. Crease edges are bounded by their length either way.
enum class SizeMeasure { edge, radius };

// Section 2.5.2.2. Lengths in input units; 0 picks the default stated.
struct Criteria {
  double size = 0;              // longest edge allowed; default: diagonal / 15
  SizeMeasure size_measure = SizeMeasure::edge;
  SizingOptions sizing;         // smaller sizes near features or per input vertex
  double approximation = 0;     // surface (and crease, unless crease_approximation) distance ε; default: diagonal / 500
  // A separate distance bound for crease edges: unset, `approximation`; 0,
  // none (crease edges bounded by their length alone, as CGAL 5.5's
  // Mesh_edge_criteria_3).
  std::optional<double> crease_approximation;
  double facet_radius_edge = 2; // σ_f: facet circumradius over shortest edge
  double cell_radius_edge = 2;  // σ_t: tetrahedron circumradius over shortest edge
  bool topology = true;         // restricted facets (edges) have their vertices on one patch (crease)
  bool manifold = true;         // the boundary is a 2-manifold: the disk condition at crease and corner vertices too
};

struct TetmeshOptions {
  FeatureOptions features;
  Criteria criteria;
  int passes_per_batch = 2;         // NODT passes between batches, once 3% of the vertices are new
  int final_passes = 10;            // NODT passes once refinement is done
  bool perturb = true;              // final sliver perturbation
  double sliver_degrees = 15;       // perturbation targets tetrahedra with a smaller dihedral angle
  double excellent_min = 45, excellent_max = 95;  // dihedral interval of an excellent tetrahedron (locking)
  // K of the dynamic K-Lipschitz sizing the optimisation keeps (section
  // 2.5.2.8); 0 optimises towards the criteria's sizing alone.
  double sizing_lipschitz = 1;
  std::uint64_t seed = 1;           // random choices (multiple choice, perturbation)
  std::size_t max_vertices = 1'000'000;
  int max_batches = 500;
};

struct PhaseTimes {
  double initialisation = 0, refinement = 0, optimisation = 0, perturbation = 0;
};

struct TetmeshResult {
  TetMesh mesh;                     // boundary facets tagged by patch, feature edges by crease
  std::size_t batches = 0, steiner_points = 0;
  std::size_t bad_left = 0;         // bad elements when refinement stopped (a cap, or no Steiner point left to insert)
  bool hit_vertex_cap = false;
  std::size_t perturbed_vertices = 0, slivers_before_perturbation = 0;
  std::size_t slivers_broken_from_outside = 0;  // by a neighbour moved into their circumsphere
  std::size_t perturbation_moves_tried = 0;     // trial positions the perturbation drew
  bool perturbation_out_of_moves = false;       // its move budget ran out with slivers left
  std::size_t rolled_back_vertices = 0;  // moved back after final passes that broke a criterion (per round, each once)
  double size = 0, approximation = 0;  // the criteria used
  double crease_approximation = 0;     // the crease edges' distance bound used (infinity: none)
  double crease_deviation = 0;         // farthest point of an output crease edge from its input crease
  std::size_t feature_vertices = 0, creases = 0, patches = 0;
  PhaseTimes seconds;
};

// Throws InputError for a surface that is empty, open, non-manifold, not
// consistently oriented, degenerate or self-intersecting (naming the first
// bad element), and for out-of-range sharp edges or tip vertices.
void check_surface(const TriangleMesh& surface, const TetmeshOptions& options, Progress& progress);

TetmeshResult tetmesh(const TriangleMesh& surface, const TetmeshOptions& options, Progress& progress);

// The trial moves the sliver perturbation may make on a triangulation of this
// many vertices (the bounding box's included): 40 a vertex and at least
// 50,000. The bench models use up to 11 a vertex (the elephant). A backstop
// for meshes whose refinement stalled (returned with bad_left > 0), which
// can keep hundreds of slivers: at 300 tries a vertex, fuzzed ones took
// minutes.
constexpr std::size_t kPerturbationMovesPerVertex = 40, kPerturbationMovesAtLeast = 50000;
std::size_t perturbation_move_budget(std::size_t vertices);

}  // namespace varimesh::tetmesh
