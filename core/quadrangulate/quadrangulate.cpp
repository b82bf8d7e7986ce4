#include "quadrangulate/quadrangulate.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <stdexcept>
#include <unordered_map>

#include "common/blas.h"
#include "common/error.h"
#include "mesh/adjacency.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/simplify.h"
#include "mesh/statistics.h"
#include "mesh/validate.h"
#include "mesh/vector_math.h"
#include "quadrangulate/crease_snap.h"
#include "quadrangulate/repair.h"
#include "quadrangulate/untangle.h"
#include "quadrangulate/weights.h"

namespace varimesh::quadrangulate {
namespace {

// The Euler characteristic and closedness of the surface parameterized,
// which the repair of non-quad faces restores in the tiling.
InputTopology input_topology(const TriangleMesh& mesh, const TriangleAdjacency& adjacency) {
  std::size_t boundary_edges = 0;
  for (const auto& around : adjacency.neighbor)
    for (Index g : around) boundary_edges += g < 0;
  std::vector<char> used(mesh.positions.size(), 0);
  for (const auto& t : mesh.triangles)
    for (Index v : t) used[v] = 1;
  const long vertices = long(std::count(used.begin(), used.end(), 1));
  const long faces = long(mesh.triangles.size()), edges = long((3 * mesh.triangles.size() + boundary_edges) / 2);
  return {.euler = vertices - edges + faces, .closed = boundary_edges == 0};
}

// A parameterization can collapse (integer lines too few for the surface's
// topology, or creases pinning it past what whole numbers allow: a random
// sweep found 5% of coarse tori and genus-2 blocks tiled with no quads, or
// with holes and pinches) and contour into no tiling or a broken one. That
// is refused, naming the parameter that most often mends it (in the sweep,
// ignoring the creases mended 30 of 44 such inputs; most of the rest asked
// for under 50 quads), rather than returned as a tiling.
void require_sound_tiling(const Quadrangulation& q, const InputTopology& topology, const QuadrangulateOptions& options,
                          Progress& progress) {
  std::string wrong;
  if (q.tiling.face_count() == 0) {
    wrong = "no faces";
  } else {
    const SurfaceStatistics s = surface_statistics(q.tiling, {.self_intersections = false}, progress);
    if (!s.manifold) wrong = "a non-manifold surface";
    else if (s.closed != topology.closed) wrong = topology.closed ? "holes in a closed surface" : "no border on an open surface";
    else if (topology.euler && s.euler_characteristic != *topology.euler)
      wrong = "Euler characteristic " + std::to_string(s.euler_characteristic) + " for the input's " + std::to_string(*topology.euler);
    if (wrong.empty()) return;
    wrong = std::to_string(q.tiling.face_count()) + " faces forming " + wrong;
  }
  const bool automatic = options.mode == QuadrangulateOptions::Mode::Automatic;
  std::string text = "the tiling came out broken (" + wrong + ", for about " + std::to_string(q.expected_quads) +
                     " quads planned): the integer parameterization collapsed";
  std::string field;
  if (!automatic) {
    field = "params.graph";
    text += "; check the singularity graph's isoline counts";
  } else if (q.feature_edges > 0) {
    field = "params.feature_angle";
    text += "; the " + std::to_string(q.feature_edges) + " crease edges sharper than feature_angle " +
            std::to_string(int(std::lround(options.feature_angle_degrees))) +
            " constrain it, and a larger feature_angle (fewer creases) often mends it";
  } else if (options.target_edge_length) {
    field = "params.target_edge_length";
    text += "; more quads (a shorter target_edge_length) often mend it";
  } else {
    field = "params.target_quads";
    text += "; more quads (target_quads) often mend it";
  }
  throw InputError("tiling_failed", text, at_field(field));
}

void check_mesh(const TriangleMesh& mesh) {
  if (mesh.triangles.empty()) throw InputError("empty", "the mesh has no faces", at_field("input"));
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (Index v : mesh.triangles[f])
      if (v < 0 || std::size_t(v) >= mesh.positions.size())
        throw InputError("index_out_of_range", "face " + std::to_string(f) + " uses vertex " + std::to_string(v) +
                                                   ", out of range",
                         at_element("face", std::int64_t(f)));
  ValidationReport report = validate(to_polygon_mesh(mesh), 1);
  require_manifold(report);
  require_oriented(report);
  require_no_degenerate_faces(report);
}

// Quads the meta-parameters ask for: the meta-faces' areas in the (u, v) plane.
std::size_t expected_quads(const MetaGraph& graph, const MetaParameters& meta) {
  double total = 0;
  for (const auto& cycle : graph.face_cycle) {
    double twice_area = 0;
    for (std::size_t i = 0; i < cycle.size(); ++i) {
      const UV& a = meta.corner[cycle[i]];
      const UV& b = meta.corner[cycle[(i + 1) % cycle.size()]];
      twice_area += a[0] * b[1] - a[1] * b[0];
    }
    total += std::abs(twice_area) / 2;
  }
  if (!(total < 1e18)) return std::numeric_limits<std::size_t>::max();  // past any count: llround would be undefined
  return std::size_t(std::llround(total));
}

void check_quad_count(std::size_t quads, const QuadrangulateOptions& options) {
  if (quads <= kMaxQuads) return;
  const std::string count = quads == std::numeric_limits<std::size_t>::max() ? "more than 1e18" : "about " + std::to_string(quads);
  throw InputError("too_many_quads", "these parameters ask for " + count + " quads; at most " +
                                         std::to_string(kMaxQuads) +
                                         " (give fewer isolines, fewer target_quads or a longer target_edge_length)",
                   at_field(options.target_edge_length ? "params.target_edge_length" : "params.target_quads"));
}

}  // namespace

void check_input(const TriangleMesh& mesh, const QuadrangulateOptions& options) {
  check_mesh(mesh);
  if (options.target_edge_length && !(*options.target_edge_length > 0 && std::isfinite(*options.target_edge_length)))
    throw InputError("invalid_parameter", "target_edge_length must be a positive length", at_field("params.target_edge_length"));
  if (!(options.feature_angle_degrees > 0 && options.feature_angle_degrees <= 180))
    throw InputError("invalid_parameter", "feature_angle must be in (0, 180] degrees", at_field("params.feature_angle"));
  if (options.target_quads == 0)
    throw InputError("invalid_parameter", "target_quads must be at least 1", at_field("params.target_quads"));
}

Quadrangulation plan_tiling(const TriangleMesh& mesh, const QuadrangulateOptions& options, Progress& progress) {
  progress.report("validate", 0.0);
  check_input(mesh, options);
  Quadrangulation q;
  q.mesh = mesh;
  const TriangleMesh& working = q.mesh;
  const double area = surface_area(working);
  if (options.mode == QuadrangulateOptions::Mode::Automatic) {
    q.target_edge_length = options.target_edge_length.value_or(std::sqrt(area / double(options.target_quads)));
    double quads = area / (q.target_edge_length * q.target_edge_length);
    q.expected_quads = quads < 1e18 ? std::size_t(std::llround(quads)) : std::size_t(-1);
    check_quad_count(q.expected_quads, options);
    return q;
  }
  TriangleAdjacency adjacency = build_adjacency(working);
  progress.report("singularity graph", 0.1);
  q.graph = build_meta_graph(working, adjacency, options.graph);
  assign_tags(q.graph);
  q.target_edge_length = options.target_edge_length.value_or(std::sqrt(area / double(options.target_quads)));
  progress.report("meta-system", 0.2, {{"meta_faces", double(q.graph.face_cycle.size())},
                                       {"meta_edges", double(q.graph.edge_path.size())}});
  q.meta = solve_meta_system(working, q.graph, options.graph, q.target_edge_length);
  q.expected_quads = expected_quads(q.graph, q.meta);
  check_quad_count(q.expected_quads, options);
  return q;
}

Quadrangulation quadrangulate(const TriangleMesh& mesh, const QuadrangulateOptions& options, Progress& progress) {
  // One BLAS thread for the many factorizations: OpenBLAS's spinning pool
  // took the core a concurrent job wanted (the 5,000-quad bunny beside
  // another job: 4.7 s, 3.0 s with one thread; the same when alone).
  set_blas_threads(1);
  Quadrangulation q = plan_tiling(mesh, options, progress);
  // Auto mode on an input far finer than the tiling: the field and the
  // parameterization run on a simplified copy (tens of triangles per quad are
  // plenty, and the solves grow faster than linearly), and the tiling's
  // vertices go back onto the input.
  if (options.mode == QuadrangulateOptions::Mode::Automatic) {
    const std::size_t enough =
        options.parameterized_triangles.value_or(std::max(kParameterizedTriangles, kTrianglesPerQuad * q.expected_quads));
    if (q.mesh.triangles.size() > 2 * enough) {
      progress.report("simplify", 0.01, {{"triangles", double(q.mesh.triangles.size())}, {"target", double(enough)}});
      q.mesh = simplify_to_faces(q.mesh, enough);
      q.simplified_from = mesh.triangles.size();
    }
  }
  const TriangleMesh& working = q.mesh;
  const TriangleAdjacency adjacency = build_adjacency(working);
  progress.check_cancelled();

  std::vector<std::array<Index, 2>> creases;  // auto mode: the sharp edges the field follows
  if (options.mode == QuadrangulateOptions::Mode::Automatic) {
    progress.report("cross field", 0.05);
    const FaceFrames frames = face_frames(working);
    CrossFieldOptions field_options;
    field_options.feature_angle_degrees = options.feature_angle_degrees;
    field_options.smoothing_length = q.target_edge_length;
    field_options.min_crease_length = 2 * q.target_edge_length;
    const CrossField field = smooth_cross_field(working, adjacency, frames, field_options);
    q.feature_edges = field.feature_edges;
    for (std::size_t t = 0; t < working.triangles.size(); ++t)
      for (int i = 0; i < 3; ++i)
        if (field.feature[t][i] && adjacency.neighbor[t][i] > Index(t))
          creases.push_back({working.triangles[t][i], working.triangles[t][(i + 1) % 3]});
    progress.check_cancelled();
    progress.report("parameterization", 0.2, {{"feature_edges", double(field.feature_edges)}});
    ProgressRange parameterization_progress(progress, 0.2, 0.7);
    SeamlessParameterization seamless =
        seamless_parameterization(working, adjacency, frames, field, q.target_edge_length, parameterization_progress);
    q.potentials = std::move(seamless.potentials);
    q.transitions = std::move(seamless.transitions);
    q.singularities = seamless.singularities;
    q.singular_vertices = std::move(seamless.singular_vertices);
    q.cut_edges = seamless.cut_edges;
    q.integer_variables = seamless.integer_variables;
    q.merged_singularities = seamless.merged_singularities;
    q.tips = seamless.tips;
    q.density_range = seamless.density_range;
  } else {
    progress.report("harmonic solve", 0.3, {{"independent_meta_edges", double(q.meta.independent_edges)}});
    q.potentials = solve_potentials(working, q.graph, q.meta);
    q.transitions = meta_edge_transitions(q.graph, q.meta);
  }
  progress.check_cancelled();

  // The contouring walks every integer line across every triangle: a
  // parameterization gone wrong (huge or non-finite values) must not turn
  // into an endless walk.
  double crossings = 0;
  for (const auto& corners : q.potentials.corner_uv)
    for (int axis = 0; axis < 2; ++axis) {
      double lo = std::min({corners[0][axis], corners[1][axis], corners[2][axis]});
      double hi = std::max({corners[0][axis], corners[1][axis], corners[2][axis]});
      crossings += std::isfinite(hi - lo) ? hi - lo + 1 : INFINITY;
    }
  if (!(crossings < 20.0 * double(kMaxQuads) + 4.0 * double(working.triangles.size())))
    throw std::runtime_error("the parameterization degenerated (its integer lines would cross the triangles " +
                             std::to_string(crossings) + " times)");
  progress.report("contouring", 0.7, {{"unknowns", double(q.potentials.unknowns)}, {"singularities", double(q.singularities)}});
  Contouring contouring = contour_integer_isolines(working, adjacency, q.transitions, q.potentials);
  q.tiling = std::move(contouring.mesh);
  q.broken_chains = contouring.broken_chains;
  q.dropped_faces = contouring.dropped_faces;
  // Auto mode promises quads only; a designed graph may ask for other faces
  // (the triangle fans of a pole), so its tiling is kept as traced.
  const InputTopology topology = input_topology(working, adjacency);
  if (options.mode == QuadrangulateOptions::Mode::Automatic) q.repair = repair_non_quads(q.tiling, topology);
  if (options.remove_degree_two) q.degree_two_removed = remove_degree_two_vertices(q.tiling);
  require_sound_tiling(q, topology, options, progress);
  progress.report("untangling", 0.95, {{"faces", double(q.tiling.face_count())},
                                      {"non_quads_found", double(q.repair.bad_faces)},
                                      {"non_quads_left", double(q.repair.unrepaired)}});
  // Closest points on the input, shared by the stages that need them.
  const bool automatic = options.mode == QuadrangulateOptions::Mode::Automatic;
  const bool relax = automatic && options.relaxation_sweeps > 0;
  const bool fit = automatic && options.surface_fit_sweeps > 0;
  std::optional<ClosestPoints> on_input;
  if (q.simplified_from > 0 || relax || fit) on_input.emplace(mesh);
  if (q.simplified_from > 0)
    for (auto& p : q.tiling.positions) p = (*on_input)(p).point;
  const Untangling untangling = untangle_faces(q.tiling, mesh, on_input ? &*on_input : nullptr);
  q.folded_faces_found = untangling.bad_before;
  q.folded_faces_left = untangling.bad_after;
  q.untangling_moves = untangling.moves;
  // On a simplified copy the creases are the copy's, within its simplification error of the input's.
  if (!creases.empty()) {
    progress.report("crease snapping", 0.96, {{"crease_edges", double(creases.size())}});
    q.crease_snapping = snap_to_creases(q.tiling, working, creases, q.target_edge_length);
  }
  if (relax) {
    progress.report("relaxation", 0.97);
    q.relaxation_moves = relax_vertices(q.tiling, *on_input, options.relaxation_sweeps, options.feature_angle_degrees);
  }
  if (fit) {
    progress.report("surface fit", 0.98, {{"sweeps", double(options.surface_fit_sweeps)}});
    q.surface_fit_moves = fit_to_surface(q.tiling, *on_input, options.surface_fit_sweeps);
  }
  q.statistics = tiling_statistics(q.tiling);
  progress.report("done", 1.0, {{"faces", double(q.tiling.face_count())}});
  return q;
}

std::size_t remove_degree_two_vertices(PolygonMesh& tiling) {
  std::vector<std::vector<Index>> faces(tiling.face_count());
  for (std::size_t f = 0; f < tiling.face_count(); ++f) faces[f].assign(tiling.face(f), tiling.face(f) + tiling.degree(f));
  std::size_t removed = 0;
  for (bool changed = true; changed;) {
    changed = false;
    std::vector<std::vector<Index>> around(tiling.positions.size());
    for (std::size_t f = 0; f < faces.size(); ++f)
      for (Index v : faces[f]) around[v].push_back(Index(f));
    for (std::size_t v = 0; v < around.size(); ++v) {
      if (around[v].size() != 2) continue;
      auto& a = faces[around[v][0]];
      auto& b = faces[around[v][1]];
      // Rotate both so v comes first: a = [v, p, ..., q] and b must be [v, q, ..., p].
      std::rotate(a.begin(), std::find(a.begin(), a.end(), Index(v)), a.end());
      std::rotate(b.begin(), std::find(b.begin(), b.end(), Index(v)), b.end());
      if (a.size() < 3 || b.size() < 3 || a[1] != b.back() || a.back() != b[1]) continue;  // v on a boundary
      std::vector<Index> merged(a.begin() + 1, a.end());
      merged.insert(merged.end(), b.begin() + 2, b.end() - 1);
      std::vector<Index> sorted = merged;
      std::sort(sorted.begin(), sorted.end());
      if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) continue;  // would repeat a vertex
      a = std::move(merged);
      b.clear();
      ++removed;
      changed = true;
      break;
    }
    faces.erase(std::remove_if(faces.begin(), faces.end(), [](const auto& f) { return f.empty(); }), faces.end());
  }
  if (removed == 0) return 0;
  tiling = polygon_mesh_from_faces(tiling.positions, faces);  // without the removed vertices
  return removed;
}

TilingStatistics tiling_statistics(const PolygonMesh& tiling) {
  TilingStatistics s;
  std::unordered_map<std::uint64_t, int> edge_uses;
  auto key = [](Index a, Index b) { return (std::uint64_t(std::min(a, b)) << 32) | std::uint64_t(std::max(a, b)); };
  std::vector<double> deviations;
  double aspect_sum = 0;
  const double diagonal = bounding_box_diagonal(tiling.positions);
  for (std::size_t f = 0; f < tiling.face_count(); ++f) {
    const std::size_t n = tiling.degree(f);
    const Index* v = tiling.face(f);
    ++s.faces_by_degree[n];
    Vector3 normal{0, 0, 0};
    for (std::size_t i = 0; i < n; ++i) {
      normal = add(normal, cross(tiling.positions[v[i]], tiling.positions[v[(i + 1) % n]]));
      ++edge_uses[key(v[i], v[(i + 1) % n])];
    }
    bool degenerate = !(norm(normal) > 1e-12 * diagonal * diagonal);
    double shortest = INFINITY, longest = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const Point3& p = tiling.positions[v[i]];
      Vector3 to_next = sub(tiling.positions[v[(i + 1) % n]], p), to_previous = sub(tiling.positions[v[(i + n - 1) % n]], p);
      shortest = std::min(shortest, norm(to_next));
      longest = std::max(longest, norm(to_next));
      if (!(dot(cross(to_next, to_previous), normal) > 0)) degenerate = true;
      if (n == 4) {
        double angle = std::atan2(norm(cross(to_next, to_previous)), dot(to_next, to_previous)) * 180 / std::numbers::pi;
        deviations.push_back(std::abs(angle - 90));
      }
    }
    s.degenerate_faces += degenerate;
    double aspect = shortest > 0 ? longest / shortest : INFINITY;
    aspect_sum += aspect;
    s.aspect_ratio_max = std::max(s.aspect_ratio_max, aspect);
  }
  if (tiling.face_count() > 0) s.aspect_ratio_mean = aspect_sum / double(tiling.face_count());
  if (!deviations.empty()) {
    std::sort(deviations.begin(), deviations.end());
    double sum = 0;
    for (double d : deviations) sum += d;
    s.angle_deviation_mean = sum / double(deviations.size());
    s.angle_deviation_p95 = deviations[std::min(deviations.size() - 1, std::size_t(0.95 * double(deviations.size())))];
    s.angle_deviation_max = deviations.back();
  }
  std::vector<int> valence(tiling.positions.size(), 0);
  std::vector<bool> on_boundary(tiling.positions.size(), false);
  for (const auto& [k, uses] : edge_uses) {
    Index a = Index(k >> 32), b = Index(k & 0xffffffffu);
    ++valence[a];
    ++valence[b];
    if (uses == 1) on_boundary[a] = on_boundary[b] = true;
  }
  for (std::size_t v = 0; v < valence.size(); ++v) {
    if (valence[v] == 0) continue;
    if (on_boundary[v]) {
      if (valence[v] != 2 && valence[v] != 3) ++s.boundary_irregular;
    } else if (valence[v] != 4) {
      ++s.irregular_by_valence[std::size_t(valence[v])];
    }
  }
  return s;
}

}  // namespace varimesh::quadrangulate
