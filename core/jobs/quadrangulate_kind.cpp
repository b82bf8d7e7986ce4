// Job kind `quadrangulate`: a manifold triangle mesh and a singularity graph in, a quad tiling out.
#include <sstream>

#include "common/error.h"
#include "jobs/artifacts.h"
#include "jobs/kinds.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/vector_math.h"
#include "quadrangulate/quadrangulate.h"

namespace varimesh::jobs {
using nlohmann::json;
namespace vq = varimesh::quadrangulate;

namespace {

TriangleMesh read_surface(const Input& input) {
  Geometry geometry = read_input(input.bytes, input.format);
  if (geometry.is_volume() || geometry.is_point_set())
    throw InputError("wrong_geometry", "quadrangulate needs a triangle or polygon surface mesh, got " +
                                           geometry_kind(geometry), at_field("input"));
  return triangulate(geometry.surface);
}

int tag_from(const std::string& name) {
  if (name == "u") return vq::kPlusU;
  if (name == "v") return vq::kPlusV;
  if (name == "-u") return vq::kMinusU;
  return vq::kMinusV;  // the schema admits only these four
}

vq::QuadrangulateOptions options_from(const json& params) {
  vq::QuadrangulateOptions o;
  if (params.contains("target_edge_length")) o.target_edge_length = params["target_edge_length"].get<double>();
  o.target_quads = params.value("target_quads", o.target_quads);
  o.remove_degree_two = params.value("remove_degree_two", false);
  if (params.value("mode", "designed") == "auto") {
    o.mode = vq::QuadrangulateOptions::Mode::Automatic;
    if (params.contains("graph"))
      throw InputError("invalid_parameter", "auto mode places its own singularities: leave out the graph (or use mode designed)",
                       at_field("params.graph"));
    o.feature_angle_degrees = params.value("feature_angle", o.feature_angle_degrees);
    o.relaxation_sweeps = params.value("relaxation_sweeps", o.relaxation_sweeps);
    o.surface_fit_sweeps = params.value("surface_fit_sweeps", o.surface_fit_sweeps);
    return o;
  }
  if (!params.contains("graph"))
    throw InputError("invalid_parameter", "designed mode needs a singularity graph", at_field("params.graph"));
  const json& graph = params["graph"];
  o.graph.meta_vertices = graph.at("meta_vertices").get<std::vector<Index>>();
  for (const json& e : graph.at("meta_edges")) {
    vq::MetaEdgeSpec m;
    m.from = e.at("from").get<Index>();
    m.to = e.at("to").get<Index>();
    if (e.contains("path")) m.path = e["path"].get<std::vector<Index>>();
    if (e.contains("isolines")) m.isolines = e["isolines"].get<int>();
    if (e.contains("tags")) {
      m.tag_forward = tag_from(e["tags"][0].get<std::string>());
      m.tag_backward = tag_from(e["tags"][1].get<std::string>());
    }
    o.graph.meta_edges.push_back(std::move(m));
  }
  if (graph.contains("poles"))
    for (const json& p : graph["poles"]) o.graph.pole_isolines.push_back({p.at("meta_vertex").get<Index>(), p.at("isolines").get<int>()});
  return o;
}

// The input with the (u, v) of every triangle corner as OBJ texture coordinates.
std::string parameterization_obj(const TriangleMesh& mesh, const vq::Potentials& potentials) {
  std::ostringstream out;
  out.precision(17);
  out << "# varimesh quadrangulate: (u, v) per triangle corner; integer isolines are the tiling's edges\n";
  for (const Point3& p : mesh.positions) out << "v " << p[0] << ' ' << p[1] << ' ' << p[2] << '\n';
  for (const auto& corners : potentials.corner_uv)
    for (const auto& uv : corners) out << "vt " << uv[0] << ' ' << uv[1] << '\n';
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    out << 'f';
    for (int k = 0; k < 3; ++k) out << ' ' << mesh.triangles[t][k] + 1 << '/' << 3 * t + k + 1;
    out << '\n';
  }
  return out.str();
}

json statistics_of(const vq::Quadrangulation& q) {
  json s;
  const auto& t = q.statistics;
  std::size_t faces = q.tiling.face_count();
  json by_degree = json::object(), by_valence = json::object(), continuity = json::object();
  for (const auto& [degree, count] : t.faces_by_degree) by_degree[std::to_string(degree)] = count;
  for (const auto& [valence, count] : t.irregular_by_valence) by_valence[std::to_string(valence)] = count;
  std::size_t irregular = t.boundary_irregular;
  for (const auto& [valence, count] : t.irregular_by_valence) irregular += count;
  for (std::size_t e = 0; e < q.meta.continuity.size(); ++e) {
    std::string name = vq::continuity_name(q.meta.continuity[e]);
    if (e >= q.graph.edge_path.size() || q.graph.edge_path[e].size() > 1) continuity[name] = continuity.value(name, 0) + 1;
  }
  std::size_t quads = t.faces_by_degree.count(4) ? t.faces_by_degree.at(4) : 0;
  if (q.graph.face_cycle.empty()) {  // automatic mode
    s["field"] = {{"singularities", q.singularities},
                  {"merged_singularities", q.merged_singularities},
                  {"tips", q.tips},
                  {"feature_edges", q.feature_edges},
                  {"cut_edges", q.cut_edges},
                  {"integer_variables", q.integer_variables},
                  {"target_edge_length", q.target_edge_length},
                  {"quad_density", {{"min", q.density_range[0]}, {"max", q.density_range[1]}}},
                  {"parameterized_triangles", q.mesh.triangles.size()},
                  {"simplified_from_triangles", q.simplified_from}};
  } else {
    s["graph"] = {{"meta_faces", q.graph.face_cycle.size()},
                  {"meta_edges", q.graph.edge_path.size()},
                  {"continuity", continuity},
                  {"isolines", q.meta.isolines},
                  {"independent_meta_edges", q.meta.independent_edges},
                  {"target_edge_length", q.target_edge_length}};
  }
  s["solve"] = {{"unknowns", q.potentials.unknowns}, {"flipped_triangles", q.potentials.flipped_triangles},
                {"expected_quads", q.expected_quads}};
  s["contouring"] = {{"broken_isolines", q.broken_chains}, {"dropped_faces", q.dropped_faces},
                     {"degree_two_removed", q.degree_two_removed},
                     {"non_quads_found", q.repair.bad_faces},
                     {"slits_dropped", q.repair.slits},
                     {"patches_refilled", q.repair.patches},
                     {"non_quads_left", q.repair.unrepaired},
                     {"holes_refilled", q.repair.holes - q.repair.holes_left}};
  s["untangling"] = {{"folded_faces_found", q.folded_faces_found},
                     {"folded_faces_left", q.folded_faces_left},
                     {"vertex_moves", q.untangling_moves},
                     {"relaxation_moves", q.relaxation_moves},
                     {"crease_snapped_vertices", q.crease_snapping.vertices_snapped},
                     {"crease_snapped_corners", q.crease_snapping.corners_snapped},
                     {"crease_snaps_refused", q.crease_snapping.moves_refused},
                     {"surface_fit_moves", q.surface_fit_moves}};
  s["output"] = {{"vertices", q.tiling.positions.size()},
                 {"faces", faces},
                 {"faces_by_degree", by_degree},
                 {"quad_fraction", faces ? double(quads) / double(faces) : 0.0},
                 {"irregular_vertices", irregular},
                 {"irregular_by_valence", by_valence},
                 {"boundary_irregular", t.boundary_irregular},
                 {"degenerate_faces", t.degenerate_faces},
                 {"angle_deviation_degrees", {{"mean", t.angle_deviation_mean}, {"p95", t.angle_deviation_p95}, {"max", t.angle_deviation_max}}},
                 {"aspect_ratio", {{"mean", t.aspect_ratio_mean}, {"max", t.aspect_ratio_max}}}};
  return s;
}

}  // namespace

JobKind quadrangulate_kind() {
  JobKind kind;
  kind.name = "quadrangulate";
  kind.summary = "Quad tiling from two potentials whose integer isolines close into quads: along a designed singularity graph, or automatic from a cross field";
  kind.admit = [](const Input& input, const json& params) {
    TriangleMesh mesh = read_surface(input);
    NullProgress progress;
    vq::plan_tiling(mesh, options_from(params), progress);
  };
  kind.run = [](const Input& input, const json& params, Progress& progress) {
    progress.report("read", 0.0);
    TriangleMesh mesh = read_surface(input);
    ProgressRange algorithm_progress(progress, 0.0, 0.9);
    // An empty or broken tiling is refused inside (tiling_failed).
    vq::Quadrangulation q = vq::quadrangulate(mesh, options_from(params), algorithm_progress);

    Outcome outcome;
    outcome.statistics = statistics_of(q);
    if (params.value("distances", true)) {
      ProgressRange distance_progress(progress, 0.9, 1.0);
      SurfaceDistance d = surface_distance(triangulate(q.tiling), mesh, distance_progress);
      double diagonal = bounding_box_diagonal(mesh.positions);
      if (!(diagonal > 0)) diagonal = 1;
      outcome.statistics["distance"] = {{"hausdorff", d.hausdorff() / diagonal}, {"mean", d.mean() / diagonal},
                                        {"relative_to", "input bounding-box diagonal"}};
    }
    // Each face's index as its label: Draco downloads carry the triangles of
    // a quad with the same label, so a client rebuilds the quads exactly.
    PolygonMesh tiling = std::move(q.tiling);
    tiling.face_labels.resize(tiling.face_count());
    for (std::size_t f = 0; f < tiling.face_count(); ++f) tiling.face_labels[f] = Index(f);
    outcome.artifacts.push_back(store_geometry("mesh", std::move(tiling)));
    Artifact uv;
    uv.name = "parameterization";
    uv.geometry = "parameterization";
    uv.storage_format = "obj";
    uv.bytes = parameterization_obj(mesh, q.potentials);
    outcome.artifacts.push_back(std::move(uv));
    progress.report("done", 1.0);
    return outcome;
  };
  return kind;
}

}  // namespace varimesh::jobs
