// Job kind `approximate`: parameters in, Variational Shape Approximation, statistics and artifacts out.
#include "approximate/approximate.h"
#include "common/error.h"
#include "jobs/artifacts.h"
#include "jobs/kinds.h"
#include "jobs/statistics_json.h"
#include "mesh/adjacency.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/statistics.h"
#include "mesh/vector_math.h"

namespace varimesh::jobs {
using nlohmann::json;
namespace va = varimesh::approximate;

namespace {

constexpr std::size_t default_proxies = 200;

TriangleMesh read_surface(const Input& input) {
  Geometry geometry = read_input(input.bytes, input.format);
  if (geometry.is_volume() || geometry.is_point_set())
    throw InputError("wrong_geometry", "approximate needs a triangle or polygon surface mesh, got " +
                                           geometry_kind(geometry), at_field("input"));
  return triangulate(geometry.surface);
}

// Without k or tolerance: 200 proxies, and two per connected component for
// assemblies of many parts (a closed part needs two to be meshed), within the
// face count.
std::size_t default_k(const TriangleMesh& mesh) {
  std::vector<Index> component;
  const std::size_t components = face_components(build_adjacency(mesh), component);
  return std::min(std::max(default_proxies, 2 * components), mesh.triangles.size());
}

va::ApproximateOptions options_from(const json& params, const TriangleMesh& mesh) {
  va::ApproximateOptions o;
  o.partition.metric = params.value("metric", "l21") == "l2" ? va::Metric::L2 : va::Metric::L21;
  if (params.contains("k")) o.partition.proxies = params["k"].get<std::size_t>();
  else if (params.contains("tolerance")) o.partition.tolerance = params["tolerance"].get<double>();
  else o.partition.proxies = default_k(mesh);
  o.partition.max_iterations = params.value("iterations", 30);
  o.partition.convergence = params.value("convergence", 1e-4);
  o.partition.teleportation = params.value("teleportation", true);
  o.partition.teleport_interval = params.value("teleport_interval", 5);
  if (params.contains("chord_tolerance")) o.meshing.chord_tolerance = params["chord_tolerance"].get<double>();
  o.meshing.economy = params.value("economy", false);
  o.meshing.fit_vertices = params.value("fit_vertices", false);
  std::string output = params.value("output", "triangles");
  o.meshing.polygons = output == "polygons";
  o.build_mesh = output == "triangles" || output == "polygons";
  return o;
}

}  // namespace

JobKind approximate_kind() {
  JobKind kind;
  kind.name = "approximate";
  kind.summary = "Variational Shape Approximation: k planar proxies (L2 or L2,1), meshed into a concise triangle or polygon mesh";
  kind.admit = [](const Input& input, const json& params) {
    TriangleMesh mesh = read_surface(input);
    const va::ApproximateOptions options = options_from(params, mesh);
    if (options.build_mesh) va::check_meshing_options(options.meshing);
    va::check_input(mesh, options.partition);
  };
  kind.run = [](const Input& input, const json& params, Progress& progress) {
    progress.report("read", 0.0);
    TriangleMesh mesh = read_surface(input);
    va::ApproximateOptions options = options_from(params, mesh);
    ProgressRange algorithm_progress(progress, 0.0, 0.85);
    va::Approximation result = va::approximate(mesh, options, algorithm_progress);
    const va::Partition& partition = result.partition;

    Outcome outcome;
    json& s = outcome.statistics;
    s["metric"] = params.value("metric", "l21");
    s["proxies"] = partition.proxies.size();
    s["components"] = result.components;
    s["energy"] = partition.energy;
    s["normalized_energy"] = partition.normalized_energy;
    s["energy_per_iteration"] = partition.energy_per_iteration;
    s["iterations"] = partition.iterations;
    s["teleports"] = partition.teleports;
    s["local_floodings"] = partition.local_floodings;
    s["local_repairs"] = partition.local_repairs;
    s["input"] = {{"vertices", mesh.positions.size()}, {"faces", mesh.triangles.size()}};

    TriangleMesh labelled = mesh;
    labelled.face_labels = partition.face_label;
    outcome.artifacts.push_back(store_geometry("labels", to_polygon_mesh(labelled)));
    PointSet proxies;
    for (const auto& p : partition.proxies) {
      proxies.positions.push_back(p.point);
      proxies.normals.push_back(p.normal);
    }
    outcome.artifacts.push_back(store_geometry("proxies", to_polygon_mesh(proxies)));

    if (result.meshing) {
      const PolygonMesh& output = result.meshing->mesh;
      s["regions_ear_clipped"] = result.meshing->regions_fallback;
      s["degenerate_triangles_flipped"] = result.meshing->degenerate_flips;
      s["chord_tolerance"] = result.meshing->tolerance;
      s["interior_anchors"] = result.meshing->interior_anchors;
      s["vertices_removed"] = result.meshing->vertices_removed;
      if (options.meshing.fit_vertices) {
        const va::VertexFitting& fitting = result.meshing->fitting;
        s["vertex_fitting"] = {{"quadric_rounds", fitting.quadric_rounds},
                               {"normal_rounds", fitting.normal_rounds},
                               {"sampled_distance_before", fitting.distance_before},
                               {"sampled_distance_after", fitting.distance_after}};
      }
      ProgressRange statistics_progress(progress, 0.85, 0.9);
      s["output"] = to_json(surface_statistics(output, {}, statistics_progress));
      if (params.value("distances", true)) {
        ProgressRange distance_progress(progress, 0.9, 1.0);
        SurfaceDistance d = surface_distance(triangulate(output), mesh, distance_progress);
        double diagonal = bounding_box_diagonal(mesh.positions);
        if (!(diagonal > 0)) diagonal = 1;
        s["distance"] = {{"hausdorff", d.hausdorff() / diagonal}, {"mean", d.mean() / diagonal},
                         {"output_to_input", d.a_to_b.max / diagonal}, {"input_to_output", d.b_to_a.max / diagonal},
                         {"relative_to", "input bounding-box diagonal"}};
      }
      outcome.artifacts.insert(outcome.artifacts.begin(), store_geometry("mesh", output));
    } else if (params.value("output", "") == "proxies") {
      Artifact a = outcome.artifacts.back();
      a.name = "mesh";
      outcome.artifacts.insert(outcome.artifacts.begin(), a);
    } else {
      Artifact a = outcome.artifacts.front();
      a.name = "mesh";
      outcome.artifacts.insert(outcome.artifacts.begin(), a);
    }
    progress.report("done", 1.0);
    return outcome;
  };
  return kind;
}

}  // namespace varimesh::jobs
