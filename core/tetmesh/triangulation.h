#pragma once
// Private to core/tetmesh: the CGAL Delaunay triangulation the mesher works
// on, with what each vertex knows of its place in the domain. Include only
// from tetmesh/*.cpp (CGAL headers are heavy).
#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Triangulation_cell_base_with_info_3.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>

#include <array>
#include <limits>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <vector>

#include "common/progress.h"
#include "mesh/circumcenter.h"
#include "mesh/types.h"
#include "tetmesh/domain.h"
#include "tetmesh/sizing.h"

namespace varimesh::tetmesh {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using CgalPoint = Kernel::Point_3;

// Where a vertex lies: fixed feature vertices and box corners never move;
// crease vertices move along their crease, surface vertices on the surface.
enum class Site : unsigned char { interior, surface, crease, feature, box };

struct VertexInfo {
  Site site = Site::interior;
  Index feature = -1;  // surface: patch; crease: crease; feature: input vertex
  bool locked = false; // all incident tetrahedra excellent: skipped by the optimisation
  Index id = -1;       // output index, set when the mesh is written
  Index serial = -1;   // insertion order: orders keys the same way in every run (addresses do not)
  double size = 0;     // the dynamic sizing at this vertex (update_dynamic_sizing); 0: not known
  // The surface vertex's patch facet error (optimize.cpp) as last computed,
  // and a fingerprint of its position and facets then: valid while they match.
  std::uint64_t facet_error_key = 0;
  double facet_error = 0;
};

struct CellInfo {
  bool known = false;   // circumcentre and inside flag computed (a move forgets them)
  bool angles_known = false;  // min/max dihedral measured since the cell was last classified
  bool changed = true;  // made or reshaped since the last restrict_to_domain
  bool inside = false;  // circumcentre inside the domain: a restricted tetrahedron
  CgalPoint circumcenter;
  float min_dihedral = 0, max_dihedral = 0;  // degrees
  // Where the inside flag was last decided, and how far from there it holds:
  // a circumcentre that moves less than that keeps the flag without a query.
  CgalPoint tested_at;
  double clearance = -1;
  // The cell's vertex indices (0-3) in serial order, and their serials:
  // filled on first use. classify() fills them, so the loops that run in
  // parallel after it only read them. Delaunay insertion, vertex removal and
  // CGAL's moves make new cells; flips re-vertex cells in place, so the moves
  // by flips (optimize.cpp) reset serials[0] to -1 on every cell they touch,
  // as any other code using CGAL's flips or dimension changes must.
  std::array<unsigned char, 4> serial_order{};
  std::array<Index, 4> serials{-1, -1, -1, -1};
  // Bit i: facet i is a restricted facet in the last restrict_to_domain
  // result (which sets them), so a lookup of the restricted facets is only
  // made where one exists.
  unsigned char restricted_facets = 0;
};

using VertexBase = CGAL::Triangulation_vertex_base_with_info_3<VertexInfo, Kernel>;
using CellBase = CGAL::Triangulation_cell_base_with_info_3<CellInfo, Kernel, CGAL::Delaunay_triangulation_cell_base_3<Kernel>>;
using DataStructure = CGAL::Triangulation_data_structure_3<VertexBase, CellBase>;
using Delaunay = CGAL::Delaunay_triangulation_3<Kernel, DataStructure>;
using VertexHandle = Delaunay::Vertex_handle;
using CellHandle = Delaunay::Cell_handle;

inline Point3 to_point(const CgalPoint& p) { return {p.x(), p.y(), p.z()}; }
inline CgalPoint to_cgal(const Point3& p) { return {p[0], p[1], p[2]}; }
// None for a (numerically) collinear triangle.
inline std::optional<Point3> triangle_circumcenter(const Point3& a, const Point3& b, const Point3& c) {
  const CgalPoint p = to_cgal(a), q = to_cgal(b), r = to_cgal(c);
  if (!has_circumcenter(p, q, r)) return std::nullopt;
  return to_point(CGAL::circumcenter(p, q, r));
}

// A facet (edge) by its vertices in insertion order.
using FacetKey = std::array<VertexHandle, 3>;
FacetKey facet_key(const Delaunay::Facet& facet);
using EdgeKey = std::array<VertexHandle, 2>;
EdgeKey edge_key(VertexHandle a, VertexHandle b);
struct BySerial {
  template <std::size_t N>
  bool operator()(const std::array<VertexHandle, N>& a, const std::array<VertexHandle, N>& b) const {
    for (std::size_t i = 0; i < N; ++i)
      if (a[i]->info().serial != b[i]->info().serial) return a[i]->info().serial < b[i]->info().serial;
    return false;
  }
};

// A restricted boundary facet: its dual Voronoi edge meets the surface.
struct RestrictedFacet {
  Point3 surface_point;   // the intersection farthest from the facet's circumcentre: its Steiner point
  double error = 0;       // that distance
  Index patch = -1;
};

// A restricted crease edge: its dual Voronoi face meets a crease.
struct RestrictedEdge {
  Point3 crease_point;  // the intersection farthest from the edge's midpoint
  double error = 0;
  Index crease = -1;
};

struct RestrictedDelaunay {
  std::map<FacetKey, RestrictedFacet, BySerial> facets;
  std::map<EdgeKey, RestrictedEdge, BySerial> edges;
};

// Classifies the cells not known, then finds the restricted facets and crease
// edges. Facets between two cells unchanged since the call that gave
// `previous` keep their result from it. `previous` must be the last result
// for dt (the cells' restricted_facets flags are that call's).
RestrictedDelaunay restrict_to_domain(Delaunay& dt, const Domain& domain, const RestrictedDelaunay* previous = nullptr);

// CGAL creates cells in an order that depends on memory addresses; sorting by
// the vertices' serials makes every loop (and float sum) the same in every run.
std::array<Index, 4> serial_key(CellHandle cell);
// A cell's vertices in serial order: CGAL's vertex removal orders a new
// cell's vertices by address, and circumcentres, volumes and angles computed
// in that order differ in the last bits from run to run.
std::array<VertexHandle, 4> vertices_by_serial(CellHandle cell);
void sort_by_serials(std::vector<CellHandle>& cells);

// Computes a cell's circumcentre and inside flag unless known.
void classify(CellHandle cell, const Domain& domain);
// Moves v (unless it would collide with another vertex); the cells it
// reshaped or created (`changed`) forget what they knew. A move that breaks
// the Delaunay property also makes cells away from v. `same_cells`: set to
// whether v kept its cells (only the point changed).
bool move_vertex(Delaunay& dt, VertexHandle v, const Point3& p, std::vector<CellHandle>* changed = nullptr,
                 bool* same_cells = nullptr);

// The six dihedral angles' minimum and maximum, in degrees (mesh/statistics.h's);
// kept in a classified cell's info once measured. Not thread safe: it writes
// that cache.
std::array<double, 2> dihedral_range(CellHandle cell);

// The criteria with defaults resolved, in input units.
struct ResolvedCriteria {
  double size = 0, approximation = 0, facet_radius_edge = 2, cell_radius_edge = 2;
  // Infinity (also for criteria set by hand): crease edges are not bounded by their distance.
  double crease_approximation = std::numeric_limits<double>::infinity();
  bool size_by_radius = false;  // Criteria::size_measure == radius
  bool topology = true, manifold = true;
  const SizingField* sizing = nullptr;  // null: `size` everywhere
};

// An edge's length over the size at its midpoint (refine.cpp): above 1, too long.
double edge_size_ratio(const Point3& a, const Point3& b, const ResolvedCriteria& criteria);

// The radius of the tube around each acute crease, 0 for the others
// (refine.cpp): set on the domain before the initial vertices.
std::vector<double> acute_crease_tubes(const Domain& domain, const ResolvedCriteria& criteria);

// Section 2.5.2.3 (refine.cpp): box corners, feature vertices, the minimum
// samples of each crease and patch, and (with a constant size and no acute
// crease) interior vertices on a body-centred cubic lattice.
void insert_initial_vertices(Delaunay& dt, const Domain& domain, const ResolvedCriteria& criteria);

// Sections 2.5.2.5 to 2.5.2.7 (refine.cpp): one batch. Finds the bad crease
// edges, facets and tetrahedra, and inserts the Steiner points of an
// independent set of conflict regions: edges then facets worst first, then
// tetrahedra by multiple choice. Encroached facets and edges are refined
// instead of the points that encroach them. `restricted` must be the last
// restrict_to_domain result, with dt unchanged since: the encroachment check
// reads the cells' restricted-facet flags that call set.
struct BatchResult {
  std::size_t inserted = 0, bad_edges = 0, bad_facets = 0, bad_tetrahedra = 0;
  std::size_t bad_vertices = 0;  // failing the topological disk condition
  double worst_dihedral = 180;   // over the restricted tetrahedra before the batch
  std::size_t bad() const { return bad_edges + bad_facets + bad_tetrahedra + bad_vertices; }
};
// `last_resort`: when nothing else can be inserted, the disk condition's
// candidates are taken down to a tenth of the usual distance from the ends
// of their edges (facets): for a refinement that would otherwise stall on them.
BatchResult refine_batch(Delaunay& dt, const Domain& domain, const RestrictedDelaunay& restricted,
                         const ResolvedCriteria& criteria, std::mt19937_64& rng, bool last_resort = false);

// The elements failing a criterion now, as refine_batch finds them
// (refine.cpp): the bad crease edges, facets and tetrahedra, and the
// vertices failing a disk condition, each by its vertices (and their
// serials, sorted: the element's identity). `restricted` as for refine_batch.
struct Failure {
  std::vector<VertexHandle> vertices;
  std::vector<Index> serials;
};
std::vector<Failure> find_failures(Delaunay& dt, const Domain& domain, const RestrictedDelaunay& restricted,
                                   const ResolvedCriteria& criteria);

// Section 2.5.2.8 (optimize.cpp): one Natural-ODT pass over the unlocked
// vertices, boundary vertices projected back onto their patch or crease;
// tetrahedra weighted by the density 1 / size³ when the size varies.
struct PassResult {
  std::size_t moved = 0, locked = 0;
  double energy = 0;         // ODT energy of the restricted tetrahedra after the pass (when measured)
  double min_dihedral = 180; // over the restricted tetrahedra after the pass (when measured)
};
// `criteria` null: tetrahedra weighted by the dynamic sizes only, no ε or
// size checks. Otherwise the weights also follow its sizing field; with
// approximation ε > 0, a surface vertex does not move where one of its
// boundary facets on its own patch would have its circumcentre farther than
// ε/2 from the surface (and farther than before); and, unless the domain has
// acute-crease tubes, a crease vertex does not move where an edge to a
// neighbour on its crease (or a corner ending it) would go from within the
// size bound to past it. No boundary vertex moves where its shortest edge
// would collapse.
PassResult nodt_pass(Delaunay& dt, const Domain& domain, double excellent_min, double excellent_max, bool measure,
                     const ResolvedCriteria* criteria = nullptr);

// Section 2.5.2.8, variable sizing (optimize.cpp): each vertex of a restricted
// tetrahedron gets the mean length of its edges in restricted tetrahedra,
// then the largest values are lowered until the sizing is K-Lipschitz along
// the edges (h(v) ≤ h(w) + K |vw|). nodt_pass weighs tetrahedra by the density
// 1 / h³ of these sizes, so that it keeps the density the refinement put
// where the surface needed it instead of spreading it back to uniform.
void update_dynamic_sizing(Delaunay& dt, double lipschitz);

// What optimisation passes are undone to (optimize.cpp): the positions by
// vertex serial, and the elements failing then (a criterion, or slivers:
// restricted tetrahedra with a dihedral angle under `sliver_degrees`).
struct PositionSnapshot {
  std::vector<std::optional<CgalPoint>> positions;
  std::set<std::vector<Index>> failing;  // Failure::serials
};
// `restricted` must be the last restrict_to_domain result for dt.
PositionSnapshot snapshot_positions(Delaunay& dt, const Domain& domain, const RestrictedDelaunay& restricted,
                                    const ResolvedCriteria& criteria, double sliver_degrees);
// Rollback ([KS07]): the vertices of each element failing now (as above) but
// not at the snapshot go back to where the snapshot had them; while such
// failures remain, their 1-ring neighbours too (up to six rounds in all).
// `restricted` as for snapshot_positions; it is kept up to date. Returns the
// vertices moved back (each once).
std::size_t roll_back_failures(Delaunay& dt, const Domain& domain, RestrictedDelaunay& restricted,
                               const ResolvedCriteria& criteria, double sliver_degrees, const PositionSnapshot& before);

// Section 2.5.2.9 (optimize.cpp): random perturbation of the vertices of
// slivers, each move kept only when it removes incident slivers (or raises
// their smallest angle) without changing how many incident facets bound the
// mesh, bringing an interior vertex onto the boundary, or stretching an edge
// past the size. Slivers left after that (their vertices all on creases or the
// surface, which move only along them) are broken from outside: a neighbour
// moved into a sliver's circumsphere, over its middle (the reference's closing
// remark on relocation that violates the empty-sphere property).
struct PerturbResult {
  std::size_t slivers_before = 0, slivers_after = 0, vertices_moved = 0;
  std::size_t broken_from_outside = 0;  // slivers removed by moving a neighbour into their circumsphere
  std::size_t moves_tried = 0;          // trial positions drawn (each kept, undone, or refused before the move)
  bool out_of_moves = false;            // stopped by the move budget (perturb_slivers) with slivers left
};
// Trial moves in all: `move_budget`, by default perturbation_move_budget of
// the mesh's vertex count (tetmesh.h). Reports its moves to `progress` as it goes.
PerturbResult perturb_slivers(Delaunay& dt, const Domain& domain, const ResolvedCriteria& criteria, double bound_degrees,
                              std::mt19937_64& rng, Progress& progress, std::optional<std::size_t> move_budget = {});

// Statistics of the restricted tetrahedra (cells must be classified).
struct QualitySummary {
  std::size_t tetrahedra = 0, slivers = 0;
  double min_dihedral = 180, max_dihedral = 0;
};
QualitySummary restricted_quality(const Delaunay& dt, double sliver_degrees);

}  // namespace varimesh::tetmesh
