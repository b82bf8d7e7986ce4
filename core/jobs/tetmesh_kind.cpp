// Job kind `tetmesh`: a closed triangle surface in, a tetrahedral mesh of its volume out.
#include <cmath>
#include <numbers>

#include "common/error.h"
#include "jobs/artifacts.h"
#include "jobs/kinds.h"
#include "jobs/statistics_json.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/statistics.h"
#include "mesh/validate.h"
#include "mesh/vector_math.h"
#include "tetmesh/tetmesh.h"

namespace varimesh::jobs {
using nlohmann::json;
namespace vt = varimesh::tetmesh;

namespace {

TriangleMesh read_surface(const Input& input) {
  Geometry geometry = read_input(input.bytes, input.format);
  if (geometry.is_volume() || geometry.is_point_set())
    throw InputError("wrong_geometry", "tetmesh needs a closed triangle surface, got " + geometry_kind(geometry),
                     at_field("input"));
  return triangulate(geometry.surface);
}

vt::TetmeshOptions options_from(const json& params) {
  vt::TetmeshOptions o;
  o.criteria.size = params.value("size", 0.0);
  o.criteria.approximation = params.value("approximation", 0.0);
  if (params.contains("crease_approximation")) o.criteria.crease_approximation = params["crease_approximation"].get<double>();
  const std::string size_measure = params.value("size_measure", "edge");
  if (size_measure != "edge" && size_measure != "radius")
    throw InputError("invalid_parameter", "size_measure must be \"edge\" or \"radius\", got \"" + size_measure + "\"",
                     at_field("params.size_measure"));
  o.criteria.size_measure = size_measure == "radius" ? vt::SizeMeasure::radius : vt::SizeMeasure::edge;
  o.criteria.facet_radius_edge = params.value("facet_radius_edge", o.criteria.facet_radius_edge);
  if (params.contains("facet_angle")) {
    // CGAL's facet_angle: a triangle's circumradius over its shortest edge is
    // 1 / (2 sin) of its smallest angle.
    if (params.contains("facet_radius_edge"))
      throw InputError("invalid_parameter", "give facet_angle or facet_radius_edge, not both: they are the same bound",
                       at_field("params.facet_angle"));
    const double degrees = params["facet_angle"].get<double>();  // within [1, 30]: the schema's range
    o.criteria.facet_radius_edge = 1 / (2 * std::sin(degrees * std::numbers::pi / 180));
  }
  o.criteria.cell_radius_edge = params.value("cell_radius_edge", o.criteria.cell_radius_edge);
  o.criteria.topology = params.value("topology", o.criteria.topology);
  o.criteria.manifold = params.value("manifold", o.criteria.manifold);
  if (params.contains("sizing")) {
    const json& sizing = params["sizing"];
    o.criteria.sizing.feature_size = sizing.value("feature_size", 0.0);
    o.criteria.sizing.growth = sizing.value("growth", 0.0);
    if (sizing.contains("vertex_sizes")) o.criteria.sizing.vertex_sizes = sizing["vertex_sizes"].get<std::vector<double>>();
  }
  o.features.sharp_angle_degrees = params.value("feature_angle", o.features.sharp_angle_degrees);
  if (params.contains("min_crease_length")) o.features.min_crease_length = params["min_crease_length"].get<double>();
  if (params.contains("sharp_edges"))
    for (const auto& e : params["sharp_edges"]) o.features.sharp_edges.push_back({e[0].get<Index>(), e[1].get<Index>()});
  if (params.contains("tip_vertices"))
    for (const auto& v : params["tip_vertices"]) o.features.tip_vertices.push_back(v.get<Index>());
  o.final_passes = params.value("optimisation_passes", o.final_passes);
  o.passes_per_batch = params.value("passes_per_batch", o.passes_per_batch);
  o.sizing_lipschitz = params.value("sizing_lipschitz", o.sizing_lipschitz);
  o.perturb = params.value("perturb", o.perturb);
  o.sliver_degrees = params.value("sliver_angle", o.sliver_degrees);
  if (params.contains("excellent_interval")) {
    o.excellent_min = params["excellent_interval"][0].get<double>();
    o.excellent_max = params["excellent_interval"][1].get<double>();
    if (!(o.excellent_min < o.excellent_max))
      throw InputError("invalid_parameter", "excellent_interval must be [low, high] with low < high",
                       at_field("params.excellent_interval"));
  }
  o.max_vertices = params.value("max_vertices", o.max_vertices);
  o.seed = params.value("seed", o.seed);
  return o;
}

}  // namespace

JobKind tetmesh_kind() {
  JobKind kind;
  kind.name = "tetmesh";
  kind.summary = "Isotropic tetrahedral mesh of a closed surface's volume (Delaunay refinement, Natural ODT, sliver perturbation)";
  kind.admit = [](const Input& input, const json& params) {
    NullProgress progress;
    vt::check_surface(read_surface(input), options_from(params), progress);
  };
  kind.run = [](const Input& input, const json& params, Progress& progress) {
    progress.report("read", 0.0);
    TriangleMesh surface = read_surface(input);
    ProgressRange algorithm_progress(progress, 0.0, 0.9);
    const vt::TetmeshOptions options = options_from(params);
    vt::TetmeshResult r = vt::tetmesh(surface, options, algorithm_progress);

    Outcome outcome;
    json& s = outcome.statistics;
    s["features"] = {{"feature_vertices", r.feature_vertices}, {"creases", r.creases}, {"patches", r.patches}};
    s["criteria"] = {{"size", r.size}, {"size_measure", params.value("size_measure", "edge")}, {"approximation", r.approximation},
                     // null: crease edges bounded by their length alone
                     {"crease_approximation", std::isfinite(r.crease_approximation) ? json(r.crease_approximation) : json(nullptr)},
                     {"facet_radius_edge", options.criteria.facet_radius_edge}, {"cell_radius_edge", options.criteria.cell_radius_edge}};
    s["batches"] = r.batches;
    s["steiner_points"] = r.steiner_points;
    s["bad_elements_left"] = r.bad_left;
    s["hit_vertex_limit"] = r.hit_vertex_cap;
    s["rolled_back_vertices"] = r.rolled_back_vertices;
    s["perturbation"] = {{"slivers_before", r.slivers_before_perturbation},
                         {"vertices_moved", r.perturbed_vertices},
                         {"broken_from_outside", r.slivers_broken_from_outside},
                         {"moves_tried", r.perturbation_moves_tried},
                         {"out_of_moves", r.perturbation_out_of_moves}};
    s["seconds"] = {{"initialisation", r.seconds.initialisation}, {"refinement", r.seconds.refinement},
                    {"optimisation", r.seconds.optimisation}, {"perturbation", r.seconds.perturbation}};
    if (r.mesh.tets.empty())
      throw InputError("empty_mesh", "no tetrahedron is inside the surface at this size; try a smaller size",
                       at_field("params.size"));
    ProgressRange statistics_progress(progress, 0.9, 0.95);
    s["output"] = to_json(tet_statistics(r.mesh, statistics_progress));
    // Boundary Hausdorff distance to the input, relative to its diagonal.
    PolygonMesh boundary = boundary_surface(r.mesh);
    ProgressRange distance_progress(progress, 0.95, 1.0);
    const TriangleMesh boundary_triangles = triangulate(boundary);
    SurfaceDistance d = surface_distance(boundary_triangles, surface, distance_progress, 100'000);
    double diagonal = bounding_box_diagonal(surface.positions);
    if (!(diagonal > 0)) diagonal = 1;
    s["boundary_distance"] = {{"hausdorff", d.hausdorff() / diagonal}, {"mean", d.mean() / diagonal},
                              {"relative_to", "input bounding-box diagonal"}};
    s["crease_deviation"] = {{"max", r.crease_deviation / diagonal}, {"relative_to", "input bounding-box diagonal"}};
    const ValidationReport report = validate(boundary, 1);
    // The facets' smallest angles against the facet bound's angle: the
    // perturbation, and Steiner points refused next to a crease, can leave
    // facets under it.
    const double bound_degrees = std::asin(1 / (2 * options.criteria.facet_radius_edge)) * 180 / std::numbers::pi;
    const AngleBoundReport facet_angles = angles_against_bound(boundary_triangles, bound_degrees);
    s["boundary"] = {{"manifold", report.non_manifold_edges == 0 && report.non_manifold_vertices == 0},
                     {"non_manifold_edges", report.non_manifold_edges},
                     {"non_manifold_vertices", report.non_manifold_vertices},
                     {"min_angle", boundary_triangles.triangles.empty() ? 0.0 : facet_angles.min_angle},
                     {"facets_under_bound", facet_angles.under_bound},
                     {"facet_bound_degrees", bound_degrees}};
    Geometry volume;
    volume.volume = std::move(r.mesh);
    volume.surface = std::move(boundary);
    outcome.artifacts.push_back(store_geometry("mesh", volume));
    progress.report("done", 1.0);
    return outcome;
  };
  return kind;
}

}  // namespace varimesh::jobs
