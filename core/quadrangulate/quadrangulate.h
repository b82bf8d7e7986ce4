#pragma once
// Job kind `quadrangulate`: quadrangle tiling by two piecewise-harmonic
// potentials with line singularities (section 2.4). Pipeline: check the
// input, build the singularity graph and its meta-faces, tag the
// meta-half-edges, solve the meta-system, solve the modified Laplace system
// for u and v, and contour their integer isolines.
#include <array>
#include <map>
#include <optional>
#include <vector>

#include "common/progress.h"
#include "mesh/types.h"
#include "quadrangulate/contour.h"
#include "quadrangulate/crease_snap.h"
#include "quadrangulate/cross_field.h"
#include "quadrangulate/harmonic.h"
#include "quadrangulate/meta_system.h"
#include "quadrangulate/repair.h"
#include "quadrangulate/seamless.h"
#include "quadrangulate/singularity_graph.h"

namespace varimesh::quadrangulate {

struct QuadrangulateOptions {
  // Designed: `graph` is the singularity graph. Automatic: a cross field
  // (cross_field.h) and a seamless parameterization along it (seamless.h)
  // stand in for the designer.
  enum class Mode { Designed, Automatic } mode = Mode::Designed;
  SingularityGraphSpec graph;
  // Automatic mode: dihedral angles sharper than this are creases the field follows.
  double feature_angle_degrees = 40;
  // Isoline counts of meta-edges without one: path length over the target
  // edge length. Unset: from target_quads (default 1000) and the surface area.
  std::optional<double> target_edge_length;
  std::size_t target_quads = 1000;
  // Merge the two faces around each interior vertex of valence 2 (a half-pole
  // becomes such a vertex between two nearly collinear edges).
  bool remove_degree_two = false;
  // Automatic mode: sweeps of tangential smoothing on the input after the
  // tiling is extracted (relax_vertices in untangle.h); 0 leaves the tiling
  // where the parameterization put it.
  int relaxation_sweeps = 40;
  // Automatic mode, last: sweeps of fit_to_surface (untangle.h), which moves
  // the vertices off the input so the tiling straddles it; 0 keeps them on it.
  int surface_fit_sweeps = 4;
  // Automatic mode: parameterize a simplified copy with this many triangles
  // when the input has more than twice as many. Unset: max(kParameterizedTriangles,
  // kTrianglesPerQuad x the quads asked for).
  std::optional<std::size_t> parameterized_triangles;
};

struct TilingStatistics {
  std::map<std::size_t, std::size_t> faces_by_degree;
  std::map<std::size_t, std::size_t> irregular_by_valence;  // interior vertices of valence != 4
  std::size_t boundary_irregular = 0;                       // boundary vertices of valence other than 2 or 3
  std::size_t degenerate_faces = 0;                         // zero area, or a corner turning the wrong way
  double angle_deviation_mean = 0, angle_deviation_p95 = 0, angle_deviation_max = 0;  // |corner - 90| in degrees
  double aspect_ratio_mean = 0, aspect_ratio_max = 0;  // longest over shortest edge of each face
};

struct Quadrangulation {
  PolygonMesh tiling;
  TriangleMesh mesh;           // the mesh parameterized
  MetaGraph graph;             // designed mode
  MetaParameters meta;
  Potentials potentials;       // the (u, v) parameterization of the input
  EdgeTransitions transitions; // its chart changes between neighbouring triangles
  // Automatic mode: the field's singular vertices, its cut graph, and the
  // integer variables rounded.
  std::size_t singularities = 0, cut_edges = 0, integer_variables = 0;
  std::vector<Index> singular_vertices;
  std::size_t feature_edges = 0, merged_singularities = 0;
  std::size_t tips = 0;  // cone-like vertices given integer (u, v): a tiling vertex on each
  std::array<double, 2> density_range{1, 1};  // quad density (1 / size) relative to the target's, least and most
  std::size_t broken_chains = 0, dropped_faces = 0;
  std::size_t degree_two_removed = 0;
  Repair repair;  // faces of the contouring that were not simple quads, refilled
  // Untangling: faces with a corner under about 3 degrees (or turning the
  // wrong way) or folded against the surface, before and after, and vertex moves.
  std::size_t folded_faces_found = 0, folded_faces_left = 0, untangling_moves = 0;
  CreaseSnapping crease_snapping;    // auto mode: tiling vertices moved onto the input's creases
  std::size_t relaxation_moves = 0;  // auto mode
  std::size_t surface_fit_moves = 0;  // auto mode
  // Auto mode: the input's triangle count when `mesh` is its simplified copy, else 0.
  std::size_t simplified_from = 0;
  double target_edge_length = 0;
  std::size_t expected_quads = 0;  // from the meta-parameters
  TilingStatistics statistics;
};

// Throws InputError for an empty, non-manifold, unoriented or degenerate mesh
// (naming the first bad element) and for parameters out of range.
void check_input(const TriangleMesh& mesh, const QuadrangulateOptions& options);

// Runs check_input, then the pipeline. Refuses (InputError) a tiling of more
// than kMaxQuads quads, counted from the meta-faces' areas in the (u, v) plane
// before anything is contoured. Sets the BLAS library to one thread,
// process-wide (common/blas.h).
Quadrangulation quadrangulate(const TriangleMesh& mesh, const QuadrangulateOptions& options, Progress& progress);

constexpr std::size_t kMaxQuads = 5'000'000;

// Auto mode parameterizes a simplified copy of an input with more than twice
// max(kParameterizedTriangles, kTrianglesPerQuad x the quads asked for)
// triangles, simplified to that many.
constexpr std::size_t kParameterizedTriangles = 150'000;
constexpr std::size_t kTrianglesPerQuad = 30;

// The stages up to the meta-system (graph, tags, isoline counts, the quad
// count check), cheap enough to run when a job is submitted. Automatic mode:
// the input check and the quad count check (surface area over the target
// edge length squared).
Quadrangulation plan_tiling(const TriangleMesh& mesh, const QuadrangulateOptions& options, Progress& progress);

TilingStatistics tiling_statistics(const PolygonMesh& tiling);

// Merges the two faces around every interior vertex of valence 2 into one
// (dropping the vertex); returns how many vertices went.
std::size_t remove_degree_two_vertices(PolygonMesh& tiling);

}  // namespace varimesh::quadrangulate
