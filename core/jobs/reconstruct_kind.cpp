// Job kind `reconstruct`: an unoriented point set in, a watertight surface and oriented points out.
#include "common/error.h"
#include "jobs/artifacts.h"
#include "jobs/kinds.h"
#include "jobs/statistics_json.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/statistics.h"
#include "mesh/vector_math.h"
#include "reconstruct/reconstruct.h"

namespace varimesh::jobs {
using nlohmann::json;
namespace vr = varimesh::reconstruct;

namespace {

PointSet read_points(const Input& input) {
  Geometry geometry = read_input(input.bytes, input.format);
  if (geometry.is_volume())
    throw InputError("wrong_geometry", "reconstruct needs a point set, got " + geometry_kind(geometry), at_field("input"));
  // A mesh's vertices are points too; its faces are ignored.
  PointSet points;
  points.positions = geometry.surface.positions;
  points.normals = geometry.surface.vertex_normals;
  return points;
}

vr::ReconstructOptions options_from(const json& params) {
  vr::ReconstructOptions o;
  const std::string denoise = params.value("denoise", std::string("auto"));
  o.denoise.mode = denoise == "on" ? vr::Denoising::on : denoise == "off" ? vr::Denoising::off : vr::Denoising::automatic;
  o.denoise.scales.neighbours = params.value("denoise_neighbours", o.denoise.scales.neighbours);
  o.denoise.scales.max_scale = params.value("denoise_max_scale", o.denoise.scales.max_scale);
  o.denoise.scales.crease_degrees = params.value("denoise_crease_angle", o.denoise.scales.crease_degrees);
  o.energy.data_fit = params.value("data_fit", o.energy.data_fit);
  o.energy.laplacian = params.value("laplacian", o.energy.laplacian);
  o.energy.l2 = params.value("l2", o.energy.l2);
  o.tensors.k_max = params.value("k_max", o.tensors.k_max);
  o.radius_edge_bound = params.value("steiner_quality", o.radius_edge_bound);
  o.max_steiner_ratio = params.value("max_steiner_ratio", o.max_steiner_ratio);
  o.use_input_normals = params.value("use_input_normals", false);
  if (params.value("contouring", std::string("surface_mesher")) == "marching_tetrahedra")
    o.contouring.method = vr::Contouring::marching_tetrahedra;
  o.max_solve_points = params.value("max_solve_points", o.max_solve_points);
  o.contouring.angle_degrees = params.value("facet_angle", o.contouring.angle_degrees);
  o.contouring.radius = params.value("facet_size", o.contouring.radius);
  o.contouring.distance = params.value("facet_distance", o.contouring.distance);
  o.contouring.vertex_fitting = params.value("vertex_fitting", o.contouring.vertex_fitting);
  return o;
}

}  // namespace

JobKind reconstruct_kind() {
  JobKind kind;
  kind.name = "reconstruct";
  kind.summary = "Watertight surface from an unoriented point set (Voronoi-PCA tensors and a generalized eigenproblem)";
  kind.admit = [](const Input& input, const json& params) {
    vr::check_points(read_points(input), options_from(params));
  };
  kind.run = [](const Input& input, const json& params, Progress& progress) {
    progress.report("read", 0.0);
    PointSet points = read_points(input);
    ProgressRange algorithm_progress(progress, 0.0, 0.85);
    vr::Reconstruction r = vr::reconstruct(points, options_from(params), algorithm_progress);

    Outcome outcome;
    json& s = outcome.statistics;
    s["input"] = {{"points", points.size()}, {"distinct_points", r.distinct_points}, {"solve_points", r.solve_points}};
    s["steiner_points"] = r.steiner_points;
    s["tetrahedra"] = r.tetrahedra;
    s["matrix_nonzeros"] = r.matrix_nonzeros;
    s["factor_nonzeros"] = r.factor_nonzeros;
    s["eigenvalue"] = r.eigenvalue;
    s["eigen_residual"] = r.eigen_residual;
    s["eigen_iterations"] = r.eigen_iterations;
    s["operator_applications"] = r.operator_applications;
    s["mean_anisotropy"] = r.mean_anisotropy;
    s["iso_value"] = r.iso_value;
    s["average_spacing"] = r.average_spacing;
    s["noise_level"] = r.noise_level;
    s["denoised"] = r.denoised;
    s["contouring"] = r.contouring == vr::Contouring::surface_mesher ? "surface_mesher" : "marching_tetrahedra";
    s["dropped_components"] = r.dropped_components;
    if (r.surface.triangles.empty())
      throw InputError("empty_surface", "the implicit function has no level set through the points", at_field("input"));
    PolygonMesh surface = to_polygon_mesh(r.surface);
    ProgressRange statistics_progress(progress, 0.85, 0.9);
    s["output"] = to_json(surface_statistics(surface, {.self_intersections = false}, statistics_progress));
    ProgressRange distance_progress(progress, 0.9, 1.0);
    PointDistance d = point_distance(points.positions, r.surface, distance_progress);
    double diagonal = bounding_box_diagonal(points.positions);
    if (!(diagonal > 0)) diagonal = 1;
    s["distance"] = {{"mean", d.mean / diagonal}, {"p95", d.p95 / diagonal}, {"max", d.max / diagonal},
                     {"from", "input points"}, {"relative_to", "input bounding-box diagonal"}};
    outcome.artifacts.push_back(store_geometry("mesh", std::move(surface)));
    if (params.value("oriented_points", true))
      outcome.artifacts.push_back(store_geometry("points", to_polygon_mesh(r.oriented_points)));
    progress.report("done", 1.0);
    return outcome;
  };
  return kind;
}

}  // namespace varimesh::jobs
