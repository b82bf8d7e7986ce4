#include "jobs/statistics_json.h"

namespace varimesh::jobs {
using nlohmann::json;

json to_json(const Histogram& h) {
  return {{"low", h.low}, {"high", h.high}, {"counts", h.counts}};
}

json to_json(const SurfaceStatistics& s) {
  json j = {
      {"vertices", s.vertices},
      {"unused_vertices", s.unused_vertices},
      {"faces", s.faces},
      {"edges", s.edges},
      {"faces_by_degree", {{"triangles", s.triangles}, {"quads", s.quads}, {"other", s.other_polygons}}},
      {"connected_components", s.connected_components},
      {"boundary_edges", s.boundary_edges},
      {"boundary_loops", s.boundary_loops},
      {"euler_characteristic", s.euler_characteristic},
      {"genus", s.genus ? json(*s.genus) : json(nullptr)},
      {"closed", s.closed},
      {"manifold", s.manifold},
      {"oriented", s.oriented},
      {"self_intersections", s.self_intersections ? json(*s.self_intersections) : json(nullptr)},
      {"bbox", {{"min", s.bbox_min}, {"max", s.bbox_max}, {"diagonal", s.bbox_diagonal}}},
      {"area", s.area},
      {"volume", s.volume ? json(*s.volume) : json(nullptr)},
  };
  if (s.faces > 0) {
    j["triangle_quality"] = {
        {"min_angle", s.min_angle},
        {"max_angle", s.max_angle},
        {"mean_min_angle", s.mean_min_angle},
        {"min_angle_histogram", to_json(s.min_angle_histogram)},
        {"max_aspect_ratio", s.max_aspect_ratio},
        {"mean_aspect_ratio", s.mean_aspect_ratio},
        {"aspect_ratio_histogram", to_json(s.aspect_ratio_histogram)},
    };
  }
  return j;
}

json to_json(const TetStatistics& s) {
  return {
      {"vertices", s.vertices},
      {"tetrahedra", s.tetrahedra},
      {"boundary_facets", s.boundary_facets},
      {"volume", s.volume},
      {"inverted_tetrahedra", s.inverted_tetrahedra},
      {"edge_length", {{"mean", s.mean_edge_length}, {"max", s.max_edge_length}}},
      {"dihedral", {{"min", s.min_dihedral}, {"max", s.max_dihedral}, {"mean", s.mean_dihedral},
                    {"histogram", to_json(s.dihedral_histogram)},
                    {"tets_below_5", s.dihedral_below_5},
                    {"tets_below_10", s.dihedral_below_10},
                    {"tets_below_15", s.dihedral_below_15}}},
      {"radius_ratio", {{"min", s.min_radius_ratio}, {"mean", s.mean_radius_ratio},
                        {"histogram", to_json(s.radius_ratio_histogram)}}},
  };
}

json to_json(const ValidationReport& r) {
  json findings = json::array();
  for (const auto& f : r.findings)
    findings.push_back({{"code", f.code}, {"element_kind", f.element_kind}, {"element", f.element},
                        {"message", f.message}});
  return {
      {"ok", r.ok()},
      {"counts", {{"repeated_vertex_faces", r.repeated_vertex_faces},
                  {"zero_area_faces", r.zero_area_faces},
                  {"non_manifold_edges", r.non_manifold_edges},
                  {"non_manifold_vertices", r.non_manifold_vertices},
                  {"orientation_conflicts", r.orientation_conflicts},
                  {"unused_vertices", r.unused_vertices}}},
      {"findings", findings},
  };
}

}  // namespace varimesh::jobs
