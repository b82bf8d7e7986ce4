#include "tetmesh/tetmesh.h"

#include <CGAL/Random.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "common/error.h"
#include "mesh/adjacency.h"
#include "mesh/convert.h"
#include "mesh/statistics.h"
#include "mesh/validate.h"
#include "mesh/vector_math.h"
#include "tetmesh/sizing.h"
#include "tetmesh/triangulation.h"

namespace varimesh::tetmesh {
namespace {

constexpr double kDefaultSizeFraction = 1.0 / 15;            // of the bounding-box diagonal
constexpr double kDefaultApproximationFraction = 1.0 / 500;  // of the bounding-box diagonal
constexpr double kVerticesPerVolume = 8.5;
// Sized by radius, a mesh needs this fraction of those where the size decides
// (the cube at diagonal / 15: 2,186 vertices against 3,257).
constexpr double kRadiusVertexFraction = 0.67;
constexpr double kOptimiseAfterFraction = 0.1;  // of the vertices, inserted since the last NODT passes
constexpr int kLaterRoundPasses = 3;

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

double enclosed_volume(const TriangleMesh& mesh) { return std::abs(signed_enclosed_volume(mesh)); }

constexpr double kSmallestApproximationFraction = 1e-9;

ResolvedCriteria resolve(const Criteria& c, double diagonal) {
  ResolvedCriteria r;
  r.size = c.size > 0 ? c.size : kDefaultSizeFraction * diagonal;
  r.approximation = c.approximation > 0 ? c.approximation : kDefaultApproximationFraction * diagonal;
  r.crease_approximation = !c.crease_approximation ? r.approximation
                           : *c.crease_approximation > 0 ? *c.crease_approximation
                                                         : std::numeric_limits<double>::infinity();
  r.facet_radius_edge = c.facet_radius_edge;
  r.cell_radius_edge = c.cell_radius_edge;
  r.size_by_radius = c.size_measure == SizeMeasure::radius;
  r.topology = c.topology;
  r.manifold = c.manifold;
  return r;
}

// A chain of sharp edges shorter than half an element, ending in a dart, is
// below what the mesh can resolve (the elephant's 79 creases of about two
// edges each pinned 74 tetrahedra under 15 degrees).
FeatureOptions resolve_features(const TetmeshOptions& options, double diagonal) {
  FeatureOptions features = options.features;
  if (!features.min_crease_length) features.min_crease_length = 0.5 * resolve(options.criteria, diagonal).size;
  return features;
}

// Restricted tetrahedra out, with boundary facets tagged by patch and the
// restricted crease edges by crease.
TetMesh extract_mesh(Delaunay& dt, const Domain& domain, const RestrictedDelaunay& restricted) {
  TetMesh out;
  Index next = 0;
  for (VertexHandle v : dt.finite_vertex_handles()) v->info().id = -1;
  auto id_of = [&](VertexHandle v) {
    if (v->info().id < 0) {
      v->info().id = next++;
      out.positions.push_back(to_point(v->point()));
    }
    return v->info().id;
  };
  std::vector<CellHandle> inside;
  for (CellHandle c : dt.finite_cell_handles())
    if (c->info().inside) inside.push_back(c);
  sort_by_serials(inside);
  for (CellHandle c : inside) {
    out.tets.push_back({id_of(c->vertex(0)), id_of(c->vertex(1)), id_of(c->vertex(2)), id_of(c->vertex(3))});
    for (int i = 0; i < 4; ++i) {
      CellHandle n = c->neighbor(i);
      if (!dt.is_infinite(n) && n->info().inside) continue;
      std::array<Index, 3> facet;
      std::array<Point3, 3> corners;
      for (int k = 1, j = 0; k < 4; ++k) {
        VertexHandle v = c->vertex((i + k) % 4);
        facet[j] = id_of(v);
        corners[j++] = to_point(v->point());
      }
      // Outward: away from the cell's fourth vertex.
      const Vector3 normal = cross(sub(corners[1], corners[0]), sub(corners[2], corners[0]));
      if (dot(normal, sub(to_point(c->vertex(i)->point()), corners[0])) > 0) std::swap(facet[1], facet[2]);
      out.boundary_facets.push_back(facet);
      auto it = restricted.facets.find(facet_key({c, i}));
      const Point3 centroid = scale(add(add(corners[0], corners[1]), corners[2]), 1.0 / 3);
      out.facet_tags.push_back(it != restricted.facets.end()
                                   ? it->second.patch
                                   : domain.features().face_patch[domain.closest_on_surface(centroid).face]);
    }
  }
  for (const auto& [key, edge] : restricted.edges) {
    if (key[0]->info().id < 0 || key[1]->info().id < 0) continue;
    out.feature_edges.push_back({key[0]->info().id, key[1]->info().id});
    out.edge_tags.push_back(edge.crease);
  }
  return out;
}

// About how many vertices a mesh of this sizing has: kVerticesPerVolume per
// size³, integrated over a 24³ grid of samples when the size varies.
double expected_vertices(const TriangleMesh& surface, const Features& features, const ResolvedCriteria& criteria,
                         const SizingOptions& options) {
  const double volume = enclosed_volume(surface);
  const double per_volume = kVerticesPerVolume * (criteria.size_by_radius ? kRadiusVertexFraction : 1.0);
  if (options.empty()) return per_volume * volume / std::pow(criteria.size, 3);
  const Domain domain(surface, features);
  const SizingField sizing(criteria.size, options, domain);
  Point3 lo = surface.positions[0], hi = lo;
  for (const auto& p : surface.positions)
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], p[k]), hi[k] = std::max(hi[k], p[k]);
  constexpr int kSamples = 24;
  double inverse_cubes = 0;
  std::size_t inside = 0;
  for (int i = 0; i < kSamples; ++i)
    for (int j = 0; j < kSamples; ++j)
      for (int k = 0; k < kSamples; ++k) {
        const Point3 p{lo[0] + (hi[0] - lo[0]) * (i + 0.5) / kSamples, lo[1] + (hi[1] - lo[1]) * (j + 0.5) / kSamples,
                       lo[2] + (hi[2] - lo[2]) * (k + 0.5) / kSamples};
        if (!domain.inside(p)) continue;
        ++inside;
        inverse_cubes += 1 / std::pow(sizing(p), 3);
      }
  if (inside == 0) return per_volume * volume / std::pow(sizing.smallest(), 3);
  return per_volume * volume * inverse_cubes / double(inside);
}

// Whether the boundary facets close up: each edge on two facets, oriented
// consistently, and one fan of facets at each vertex. Without the manifold
// criterion (`crease_fans` false) a crease or corner vertex may join several
// fans, as the disk condition is off there; elsewhere it still holds.
bool boundary_is_closed(const TetMesh& mesh, bool crease_fans) {
  TriangleMesh boundary;
  boundary.positions = mesh.positions;
  boundary.triangles = mesh.boundary_facets;
  const PolygonMesh polygons = to_polygon_mesh(boundary);
  if (is_closed_manifold(polygons)) return true;
  if (crease_fans || boundary.triangles.empty()) return false;
  const TriangleAdjacency adjacency = build_adjacency(boundary);
  if (adjacency.non_manifold_edges > 0) return false;
  for (const auto& around : adjacency.neighbor)
    for (Index g : around)
      if (g < 0) return false;
  const ValidationReport report = validate(polygons, boundary.positions.size());
  if (report.orientation_conflicts > 0) return false;
  std::vector<char> on_crease(mesh.positions.size(), 0);
  for (const auto& e : mesh.feature_edges) on_crease[e[0]] = on_crease[e[1]] = 1;
  for (const Finding& f : report.findings)
    if (f.code == "non_manifold_vertex" && !on_crease[f.element]) return false;
  return true;
}

// The input's smallest dihedral angle (inside the volume) in degrees, and an
// edge with it: where refinement has the hardest time recovering the boundary.
std::pair<double, std::array<Index, 2>> sharpest_edge(const TriangleMesh& surface) {
  const TriangleAdjacency adjacency = build_adjacency(surface);
  std::pair<double, std::array<Index, 2>> sharpest{360.0, {-1, -1}};
  const bool outward = faces_outward(surface);
  for (std::size_t f = 0; f < surface.triangles.size(); ++f)
    for (int i = 0; i < 3; ++i) {
      const Index g = adjacency.neighbor[f][i];
      if (g < Index(f)) continue;
      const Index a = surface.triangles[f][i], b = surface.triangles[f][(i + 1) % 3];
      const double dihedral = interior_dihedral_degrees(surface, Index(f), g, a, b, outward);
      if (dihedral < sharpest.first) sharpest = {dihedral, {a, b}};
    }
  return sharpest;
}

}  // namespace

void check_surface(const TriangleMesh& surface, const TetmeshOptions& options, Progress& progress) {
  if (surface.triangles.empty()) throw InputError("empty", "the surface has no faces", at_field("input"));
  require_coordinates_in_range(surface.positions);
  ValidationReport report = validate(to_polygon_mesh(surface), 1);
  require_no_degenerate_faces(report);
  require_manifold(report);
  require_oriented(report);
  TriangleAdjacency adjacency = build_adjacency(surface);
  for (std::size_t f = 0; f < surface.triangles.size(); ++f)
    for (int i = 0; i < 3; ++i)
      if (adjacency.neighbor[f][i] < 0)
        throw InputError("open_surface",
                         "the surface is not closed: the edge (" + std::to_string(surface.triangles[f][i]) + ", " +
                             std::to_string(surface.triangles[f][(i + 1) % 3]) + ") of face " + std::to_string(f) +
                             " is on a border; tetmesh needs a watertight surface",
                         at_element("face", std::int64_t(f)));
  if (std::size_t pairs = count_self_intersections(surface, progress); pairs > 0)
    throw InputError("self_intersecting", "the surface intersects itself (" + std::to_string(pairs) +
                                              " pairs of faces): it bounds no well-defined volume", at_field("input"));
  const double diagonal = bounding_box_diagonal(surface.positions);
  const ResolvedCriteria criteria = resolve(options.criteria, diagonal);
  // Below this, rounding in the surface intersections exceeds ε even on flat
  // faces: refinement would run to the vertex cap.
  if (!(criteria.approximation >= kSmallestApproximationFraction * diagonal)) {
    char text[96];
    std::snprintf(text, sizeof text, "approximation %g is below %g, 1e-9 of the bounding-box diagonal",
                  criteria.approximation, kSmallestApproximationFraction * diagonal);
    throw InputError("invalid_parameter", text, at_field("params.approximation"));
  }
  if (const auto& crease = options.criteria.crease_approximation) {
    if (!(std::isfinite(*crease) && *crease >= 0))
      throw InputError("invalid_parameter", "crease_approximation must be a finite length, at least 0 (0: no bound)",
                       at_field("params.crease_approximation"));
    if (*crease > 0 && !(*crease >= kSmallestApproximationFraction * diagonal)) {
      char text[112];
      std::snprintf(text, sizeof text, "crease_approximation %g is below %g, 1e-9 of the bounding-box diagonal",
                    *crease, kSmallestApproximationFraction * diagonal);
      throw InputError("invalid_parameter", text, at_field("params.crease_approximation"));
    }
  }
  const SizingOptions& sizing = options.criteria.sizing;
  if (!(std::isfinite(sizing.feature_size) && sizing.feature_size >= 0))
    throw InputError("invalid_parameter", "sizing.feature_size must be a finite length, at least 0", at_field("params.sizing.feature_size"));
  if (!(std::isfinite(sizing.growth) && sizing.growth >= 0))
    throw InputError("invalid_parameter", "sizing.growth must be finite and at least 0", at_field("params.sizing.growth"));
  if (!sizing.vertex_sizes.empty() && sizing.vertex_sizes.size() != surface.positions.size())
    throw InputError("invalid_parameter",
                     "sizing.vertex_sizes has " + std::to_string(sizing.vertex_sizes.size()) + " values for " +
                         std::to_string(surface.positions.size()) + " input vertices",
                     at_field("params.sizing.vertex_sizes"));
  for (std::size_t v = 0; v < sizing.vertex_sizes.size(); ++v)
    if (!(std::isfinite(sizing.vertex_sizes[v]) && sizing.vertex_sizes[v] > 0))
      throw InputError("invalid_parameter", "sizing.vertex_sizes[" + std::to_string(v) + "] must be a positive length",
                       at_field("params.sizing.vertex_sizes[" + std::to_string(v) + "]"));
  const Features features = detect_features(surface, adjacency, resolve_features(options, diagonal));  // throws on bad sharp edges or tips
  const double expected = expected_vertices(surface, features, criteria, sizing);
  if (expected > double(options.max_vertices)) {
    // A size near 0 gives an estimate past any integer (llround would be undefined).
    char count[48];
    if (expected < 1e15) std::snprintf(count, sizeof count, "about %lld", std::llround(expected));
    else if (std::isfinite(expected)) std::snprintf(count, sizeof count, "about %.2g", expected);
    else std::snprintf(count, sizeof count, "more than 1e308");
    throw InputError("invalid_parameter",
                     "the sizing would need " + std::string(count) + " vertices, more than the limit of " +
                         std::to_string(options.max_vertices),
                     at_field(sizing.empty() ? "params.size" : "params.sizing"));
  }
}

TetmeshResult tetmesh(const TriangleMesh& surface, const TetmeshOptions& options, Progress& progress) {
  auto start = std::chrono::steady_clock::now();
  check_surface(surface, options, progress);
  TetmeshResult result;
  const TriangleAdjacency adjacency = build_adjacency(surface);
  const Features features = detect_features(surface, adjacency, resolve_features(options, bounding_box_diagonal(surface.positions)));
  result.feature_vertices = features.feature_vertices.size();
  result.creases = features.creases.size();
  result.patches = features.patch_count;
  ResolvedCriteria criteria = resolve(options.criteria, bounding_box_diagonal(surface.positions));
  Domain domain(surface, features, smallest_size(criteria.size, options.criteria.sizing));
  const SizingField sizing(criteria.size, options.criteria.sizing, domain);
  if (!options.criteria.sizing.empty()) criteria.sizing = &sizing;
  domain.set_crease_tubes(acute_crease_tubes(domain, criteria));
  result.size = criteria.size;
  result.approximation = criteria.approximation;
  result.crease_approximation = criteria.crease_approximation;
  std::mt19937_64 rng(options.seed);
  // CGAL's point location walks at random from a thread-wide generator: reset
  // it so that the same seed gives the same cell order, and the same mesh.
  CGAL::get_default_random() = CGAL::Random(unsigned(options.seed));

  // 1. Initial vertices, refined with doubled (looser) criteria.
  Delaunay dt;
  insert_initial_vertices(dt, domain, criteria);
  const std::size_t initial_vertices = dt.number_of_vertices();
  ResolvedCriteria loose = criteria;
  loose.size *= 2;
  loose.sizing = nullptr;  // the constant bound is enough to seed
  loose.approximation *= 2;
  loose.crease_approximation *= 2;
  loose.facet_radius_edge = loose.cell_radius_edge = std::numeric_limits<double>::infinity();  // shape comes later
  // Each call reuses what the last one found between cells that have not changed since.
  RestrictedDelaunay restricted = restrict_to_domain(dt, domain);
  for (int batch = 0; batch < options.max_batches; ++batch) {
    if (batch > 0) restricted = restrict_to_domain(dt, domain, &restricted);
    BatchResult b = refine_batch(dt, domain, restricted, loose, rng);
    progress.report("initialisation", 0.0,
                    {{"batch", double(batch + 1)}, {"vertices", double(dt.number_of_vertices())},
                     {"bad_crease_edges", double(b.bad_edges)}, {"bad_facets", double(b.bad_facets)},
                     {"bad_tetrahedra", double(b.bad_tetrahedra)}});
    if (b.inserted == 0 || dt.number_of_vertices() >= options.max_vertices) break;
    progress.check_cancelled();
  }
  result.seconds.initialisation = seconds_since(start);

  // 2. Refinement batches interleaved with NODT passes, then the final
  // passes; refined again when those passes broke a criterion (the last
  // passes can pull a boundary facet off the surface), up to a few rounds.
  int batch = 0;
  std::size_t disk_failures_left = 0;
  // `last_resort`: the first batch may take the disk condition's candidates
  // near the ends of their edges and facets (refine_batch).
  auto refine_until_done = [&](bool last_resort = false) {
    std::size_t inserted_total = 0, inserted_since_optimisation = 0;
    for (;; ++batch) {
      auto refine_start = std::chrono::steady_clock::now();
      restricted = restrict_to_domain(dt, domain, &restricted);
      BatchResult b = refine_batch(dt, domain, restricted, criteria, rng, last_resort && inserted_total == 0);
      result.seconds.refinement += seconds_since(refine_start);
      result.bad_left = b.bad();
      disk_failures_left = b.bad_vertices;
      if (b.inserted == 0) break;
      inserted_total += b.inserted;
      ++result.batches;
      result.hit_vertex_cap = dt.number_of_vertices() >= options.max_vertices;
      if (batch + 1 >= options.max_batches || result.hit_vertex_cap) break;
      // The last batches insert a handful of points each: optimise once enough
      // points have come in since the last passes, so the tail stays cheap.
      inserted_since_optimisation += b.inserted;
      if (double(inserted_since_optimisation) >= kOptimiseAfterFraction * double(dt.number_of_vertices())) {
        auto optimise_start = std::chrono::steady_clock::now();
        if (options.sizing_lipschitz > 0) update_dynamic_sizing(dt, options.sizing_lipschitz);
        for (int p = 0; p < options.passes_per_batch; ++p) nodt_pass(dt, domain, options.excellent_min, options.excellent_max, false, &criteria);
        result.seconds.optimisation += seconds_since(optimise_start);
        inserted_since_optimisation = 0;
      }
      // Refinement converges roughly geometrically: report the bad elements left.
      progress.report("refinement", std::min(0.6, 0.6 * (1 - 1 / (1 + 0.05 * double(batch)))),
                      {{"batch", double(batch + 1)}, {"vertices", double(dt.number_of_vertices())},
                       {"bad_crease_edges", double(b.bad_edges)}, {"bad_facets", double(b.bad_facets)},
                       {"bad_tetrahedra", double(b.bad_tetrahedra)}, {"bad_disk_vertices", double(b.bad_vertices)},
                       {"worst_dihedral", b.worst_dihedral}});
      progress.check_cancelled();
    }
    return inserted_total;
  };

  // 3. Final optimisation. A round ends with the rollback of the moves that
  // broke a criterion, then refinement for what is left, so that the
  // criteria hold at the end (unless a cap stopped it: bad_left says).
  constexpr int kRounds = 5;
  for (int round = 0; round < kRounds; ++round) {
    const std::size_t inserted = refine_until_done();
    if ((round > 0 && inserted == 0) || round + 1 == kRounds || result.hit_vertex_cap || batch + 1 >= options.max_batches) break;
    auto optimise_start = std::chrono::steady_clock::now();
    // Later rounds follow a few insertions: a few passes settle them.
    const int passes = round == 0 ? options.final_passes : std::min(options.final_passes, kLaterRoundPasses);
    if (options.sizing_lipschitz > 0) update_dynamic_sizing(dt, options.sizing_lipschitz);
    // Tubes around acute creases: the wedge recovery leans on these moves
    // (with the rollback the 50-degree prism of the tests stalled).
    const bool roll_back = !domain.has_crease_tubes();
    const PositionSnapshot before_passes = roll_back ? snapshot_positions(dt, domain, restricted, criteria, options.sliver_degrees) : PositionSnapshot{};
    for (int p = 0; p < passes; ++p) {
      PassResult pass = nodt_pass(dt, domain, options.excellent_min, options.excellent_max, true, &criteria);
      progress.report("optimisation", 0.6 + 0.25 * double(p + 1) / double(passes),
                      {{"round", double(round + 1)}, {"pass", double(p + 1)}, {"energy", pass.energy},
                       {"worst_dihedral", pass.min_dihedral}, {"moved", double(pass.moved)}, {"locked", double(pass.locked)}});
      progress.check_cancelled();
      if (pass.moved == 0) break;
    }
    // Where the passes broke a criterion (mostly facets across a crease),
    // their moves are undone rather than refined (docs/tetmesh.md).
    if (roll_back) result.rolled_back_vertices += roll_back_failures(dt, domain, restricted, criteria, options.sliver_degrees, before_passes);
    result.seconds.optimisation += seconds_since(optimise_start);
  }

  // A refinement that stopped with the disk condition failing (every
  // candidate too near an end of its edge or facet: a surface vertex between
  // two close sheets of a thin part) and a boundary that does not close takes
  // those candidates as a last resort. Where the boundary closes, nothing
  // changes.
  auto boundary_closes = [&] {
    restricted = restrict_to_domain(dt, domain, &restricted);
    const TetMesh mesh = extract_mesh(dt, domain, restricted);
    return mesh.tets.empty() || boundary_is_closed(mesh, options.criteria.manifold);
  };
  // A stalled refinement whose boundary does not close up: no volume mesh of the input.
  auto refuse_open_boundary = [&] {
    const auto [dihedral, edge] = sharpest_edge(surface);
    char text[480];
    std::snprintf(text, sizeof text,
                  "the boundary could not be recovered: refinement stopped with %zu elements still failing its criteria "
                  "and the boundary facets do not form a closed%s surface; the input's sharpest dihedral angle is %.1f "
                  "degrees, at edge (%d, %d)",
                  result.bad_left, options.criteria.manifold ? " manifold" : "", dihedral, int(edge[0]), int(edge[1]));
    throw InputError("unrecoverable_boundary", text, at_field("input"));
  };
  for (int attempt = 0; attempt < 3 && disk_failures_left > 0 && !result.hit_vertex_cap && batch + 1 < options.max_batches &&
                        !boundary_closes();
       ++attempt)
    if (refine_until_done(/*last_resort=*/true) == 0) break;

  // The vertex cap stopped a refinement whose boundary does not close:
  // refused now, as nothing below changes the mesh of a capped run.
  if (result.hit_vertex_cap && !boundary_closes()) {
    char text[480];
    std::snprintf(text, sizeof text,
                  "the vertex limit of %zu stopped the refinement before the boundary was recovered (%zu elements "
                  "still failed its criteria, and the boundary facets do not close up); raise max_vertices or the size",
                  options.max_vertices, result.bad_left);
    throw InputError("unrecoverable_boundary", text, at_field("params.max_vertices"));
  }

  // Around an acute crease's tube (refine.cpp) a closed boundary is not
  // enough: a 45-degree wedge stalled with 15 facets left across it and came
  // out closed but 1.2% of the diagonal off the input. Such a mesh is refused
  // unless refinement met every criterion. Checked before the perturbation,
  // which would only spend its moves on a mesh that is refused anyway (a
  // stalled 119-vertex sphere: 94 s of them).
  if (result.bad_left > 0 && !result.hit_vertex_cap && domain.has_crease_tubes()) {
    if (!boundary_closes()) refuse_open_boundary();  // the message it had after the perturbation
    const auto [dihedral, edge] = sharpest_edge(surface);
    char text[480];
    std::snprintf(text, sizeof text,
                  "the boundary could not be recovered: refinement stopped with %zu elements still failing its criteria "
                  "next to a sharp wedge; the input's sharpest dihedral angle is %.1f degrees, at edge (%d, %d)",
                  result.bad_left, dihedral, int(edge[0]), int(edge[1]));
    throw InputError("unrecoverable_boundary", text, at_field("input"));
  }

  // 4. Sliver perturbation. Not after the vertex cap stopped refinement: the
  // perturbation is for the few slivers a finished mesh keeps, and on a
  // fuzzed double torus the cap left thousands, which it was still working
  // on after 8 minutes. Such a mesh is returned as refinement left it
  // (hit_vertex_limit says so).
  restricted = restrict_to_domain(dt, domain, &restricted);
  if (options.perturb && !result.hit_vertex_cap) {
    auto perturb_start = std::chrono::steady_clock::now();
    ProgressRange perturb_progress(progress, 0.85, 0.95);
    PerturbResult p = perturb_slivers(dt, domain, criteria, options.sliver_degrees, rng, perturb_progress);
    result.slivers_before_perturbation = p.slivers_before;
    result.perturbed_vertices = p.vertices_moved;
    result.slivers_broken_from_outside = p.broken_from_outside;
    result.perturbation_moves_tried = p.moves_tried;
    result.perturbation_out_of_moves = p.out_of_moves;
    result.seconds.perturbation = seconds_since(perturb_start);
    restricted = restrict_to_domain(dt, domain, &restricted);
  } else {
    result.slivers_before_perturbation = restricted_quality(dt, options.sliver_degrees).slivers;
  }

  result.steiner_points = dt.number_of_vertices() - initial_vertices;
  result.mesh = extract_mesh(dt, domain, restricted);
  // Refinement can stall (no Steiner point left to insert) with boundary
  // facets still failing the disk condition (the vertex cap was handled
  // above); the boundary may then not close up, and the mesh is no volume
  // mesh of the input. Refused, not returned broken. (No tetrahedron at all
  // is the job's own, clearer error.)
  if (!result.mesh.tets.empty() && !boundary_is_closed(result.mesh, options.criteria.manifold)) {
    // Without the manifold criterion nothing holds creases and corners to a
    // disk, and an edge between two crease vertices can join four facets
    // with every criterion met.
    if (result.bad_left == 0 && !options.criteria.manifold)
      throw InputError("unrecoverable_boundary",
                       "the boundary facets do not close up at the creases: with manifold off, an edge between crease "
                       "vertices can join four facets; turn manifold on",
                       at_field("params.manifold"));
    // With every criterion met, the manifold one included, the boundary is a
    // closed manifold by construction: a broken one is this code's fault.
    if (result.bad_left == 0)
      throw std::runtime_error("the boundary facets do not close up although every refinement criterion holds");
    refuse_open_boundary();
  }
  // Crease deviation: how far the output's crease edges stray from their creases.
  for (std::size_t e = 0; e < result.mesh.feature_edges.size(); ++e) {
    const Point3& a = result.mesh.positions[result.mesh.feature_edges[e][0]];
    const Point3& b = result.mesh.positions[result.mesh.feature_edges[e][1]];
    for (double t : {0.0, 0.25, 0.5, 0.75, 1.0}) {
      const Point3 p = add(scale(a, 1 - t), scale(b, t));
      result.crease_deviation = std::max(result.crease_deviation, norm(sub(p, domain.closest_on_crease(p, result.mesh.edge_tags[e]))));
    }
  }
  progress.report("output", 1.0, {{"vertices", double(result.mesh.positions.size())}, {"tetrahedra", double(result.mesh.tets.size())}});
  return result;
}

}  // namespace varimesh::tetmesh
