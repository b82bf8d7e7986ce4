// bench/tetmesh: this project's tetmesh, CGAL's make_mesh_3 (feature
// detection, then ODT, perturb and exude) and TetGen (-pq1.414 with a volume
// bound for a similar vertex count) on the same closed models, with matched
// criteria: size = diagonal / 15, ε = diagonal / 500, tetrahedra radius-edge 2,
// facets' smallest angle --facet-angle (25 degrees; ours as radius-edge 1/(2 sin)).
// Size is the longest edge allowed (the reference's sizing). CGAL bounds
// radii instead, so it gets the radii of the regular elements of that edge:
// facet_size = size / √3 (surface Delaunay ball of an equilateral facet) and
// cell_size = size √6 / 4 (circumradius of the regular tetrahedron); its
// edge_size is a length already. Ours runs twice: with size the longest edge,
// and with size_measure radius, CGAL's criteria exactly (those radii). The
// regular-radii CGAL run is compared with the second, the CGAL run whose radii
// shrink until its longest edge is size and TetGen with the first. The mean
// edge column shows the density each tool reached.
//
// usage: bench_tetmesh [--models a.off,b.off] [--tools ours,ours-radius,cgal,tetgen] [--topology on|off]
//                      [--size-divisor D] [--max-vertices N] [--facet-angle A] [--crease-distance off|on]
//        (size = diagonal / D, 15 by default; N caps our vertices, 1,000,000 by default:
//        the million-vertex run is --models fandisk.off --tools ours --size-divisor 200 --max-vertices 5000000)
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Mesh_complex_3_in_triangulation_3.h>
#include <CGAL/Mesh_criteria_3.h>
#include <CGAL/Mesh_triangulation_3.h>
#include <CGAL/Polyhedral_mesh_domain_with_features_3.h>
#include <CGAL/make_mesh_3.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>

#include "bench_common.h"
#include "cgal_convert.h"
#include "mesh/adjacency.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/io.h"
#include "mesh/statistics.h"
#include "mesh/vector_math.h"
#include "tetmesh/features.h"
#include "tetmesh/tetmesh.h"

using namespace varimesh;
using namespace varimesh::bench;

namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using SurfaceMesh = CGAL::Surface_mesh<K::Point_3>;
using Domain = CGAL::Polyhedral_mesh_domain_with_features_3<K, SurfaceMesh>;
using Tr = CGAL::Mesh_triangulation_3<Domain, CGAL::Default, CGAL::Sequential_tag>::type;
using C3t3 = CGAL::Mesh_complex_3_in_triangulation_3<Tr, Domain::Corner_index, Domain::Curve_index>;
using Criteria = CGAL::Mesh_criteria_3<Tr>;

double g_size_fraction = 1.0 / 15;  // --size-divisor
bool g_size_divisor_given = false;  // else ours keeps the library's default (the same diagonal / 15)
std::size_t g_max_vertices = 0;      // --max-vertices (0: the library's default)
constexpr double kApproximationFraction = 1.0 / 500;
bool g_topology = true;  // --topology: facets keep their vertices on one patch (both tools)
// --facet-angle: the smallest angle a restricted facet may have, both tools'
// shape bound for facets: CGAL's facet_angle, and ours as the radius-edge
// bound of that angle, 1 / (2 sin angle). 25 is CGAL's usual value.
double g_facet_angle = 25;
// --crease-distance: whether our crease edges are bounded by ε too (the
// reference's criteria, our default). CGAL 5.5's edge criteria bound the
// length alone, so off, the bench's default, gives both tools the same
// approximation criteria.
bool g_crease_distance = false;

// Where a tool's boundary vertices are, by geometry alone (so every tool is
// counted the same way): on the input's sharp edges (the feature angle, 60°,
// chains of any length), or off them and nearer one than 0.4 × size. Thin
// boundary facets between a crease and a vertex far from it are refined in
// rows towards the crease, so the second count is where a mesher spends
// surface vertices on creases (docs/tetmesh.md, Not done yet: Vertices).
struct CreaseCensus {
  std::size_t on_creases = 0, near_creases = 0;
};
CreaseCensus crease_census(const TriangleMesh& boundary, const TriangleMesh& input) {
  tetmesh::FeatureOptions options;
  options.min_crease_length = 0;
  const tetmesh::Features features = tetmesh::detect_features(input, build_adjacency(input), options);
  const double diagonal = bounding_box_diagonal(input.positions);
  const double near = 0.4 * g_size_fraction * diagonal, on = 1e-9 * diagonal;
  auto distance_to_segment = [](const Point3& p, const Point3& a, const Point3& b) {
    const Vector3 ab = sub(b, a);
    const double length2 = dot(ab, ab);
    const double t = length2 > 0 ? std::clamp(dot(sub(p, a), ab) / length2, 0.0, 1.0) : 0.0;
    return norm(sub(p, add(a, scale(ab, t))));
  };
  CreaseCensus census;
  for (const Point3& p : boundary.positions) {
    double nearest = std::numeric_limits<double>::infinity();
    for (const auto& [a, b] : features.sharp_edges)
      nearest = std::min(nearest, distance_to_segment(p, input.positions[a], input.positions[b]));
    if (nearest <= on) ++census.on_creases;
    else if (nearest < near) ++census.near_creases;
  }
  return census;
}

Row quality(const TetMesh& mesh, const TriangleMesh& input, double seconds) {
  NullProgress progress;
  TetStatistics s = tet_statistics(mesh, progress);
  Row row{{"seconds", seconds}, {"vertices", double(s.vertices)}, {"tets", double(s.tetrahedra)},
          {"min_dihedral", s.min_dihedral}, {"max_dihedral", s.max_dihedral}, {"below5", double(s.dihedral_below_5)},
          {"below10", double(s.dihedral_below_10)}, {"below15", double(s.dihedral_below_15)},
          {"mean_edge", s.mean_edge_length / bounding_box_diagonal(input.positions)},
          {"max_edge", s.max_edge_length / bounding_box_diagonal(input.positions)}};
  TriangleMesh boundary = triangulate(boundary_surface(mesh));  // faces of one tetrahedron only
  row["boundary_vertices"] = double(boundary.positions.size());
  const CreaseCensus census = crease_census(boundary, input);
  row["on_creases"] = double(census.on_creases);
  row["near_creases"] = double(census.near_creases);
  const AngleBoundReport facets = angles_against_bound(boundary, g_facet_angle);
  row["facet_min_angle"] = facets.min_angle;
  row["facets_below_angle"] = boundary.triangles.empty() ? 0 : 100.0 * double(facets.under_bound) / double(boundary.triangles.size());
  if (!boundary.triangles.empty())
    row["hausdorff"] = surface_distance(boundary, input, progress, 100'000).hausdorff() / bounding_box_diagonal(input.positions);
  return row;
}

Row run_ours(const TriangleMesh& input, tetmesh::SizeMeasure size_measure) {
  tetmesh::TetmeshOptions options;
  options.criteria.topology = g_topology;
  options.criteria.size_measure = size_measure;
  options.criteria.facet_radius_edge = 1 / (2 * std::sin(g_facet_angle * M_PI / 180));
  if (!g_crease_distance) options.criteria.crease_approximation = 0;
  if (g_size_divisor_given) options.criteria.size = g_size_fraction * bounding_box_diagonal(input.positions);
  if (g_max_vertices > 0) options.max_vertices = g_max_vertices;
  NullProgress progress;
  double start = now();
  tetmesh::TetmeshResult r = tetmesh::tetmesh(input, options, progress);
  return quality(r.mesh, input, seconds_since(start));
}

// `radius_scale` shrinks CGAL's facet and cell radii below those of the
// regular elements of edge `size`.
Row run_cgal(const TriangleMesh& input, double radius_scale = 1) {
  const double diagonal = bounding_box_diagonal(input.positions);
  const double size = g_size_fraction * diagonal, distance = kApproximationFraction * diagonal;
  double start = now();
  SurfaceMesh surface = to_cgal<K::Point_3>(input);
  Domain domain(surface);
  domain.detect_features(60);
  namespace params = CGAL::parameters;
  Criteria criteria(params::edge_size = size, params::facet_angle = g_facet_angle, params::facet_size = radius_scale * size / std::sqrt(3.0),
                    params::facet_distance = distance, params::cell_radius_edge_ratio = 2,
                    params::cell_size = radius_scale * size * std::sqrt(6.0) / 4,
                    params::facet_topology = g_topology ? CGAL::FACET_VERTICES_ON_SAME_SURFACE_PATCH : CGAL::FACET_VERTICES_ON_SURFACE);
  C3t3 c3t3 = CGAL::make_mesh_3<C3t3>(domain, criteria, params::odt(), params::perturb(), params::exude());
  const double seconds = seconds_since(start);
  TetMesh mesh;
  std::map<Tr::Vertex_handle, Index> index;
  for (auto c = c3t3.cells_in_complex_begin(); c != c3t3.cells_in_complex_end(); ++c) {
    std::array<Index, 4> t{};
    for (int i = 0; i < 4; ++i) {
      auto v = c->vertex(i);
      auto [it, inserted] = index.try_emplace(v, Index(mesh.positions.size()));
      if (inserted) mesh.positions.push_back({v->point().x(), v->point().y(), v->point().z()});
      t[i] = it->second;
    }
    mesh.tets.push_back(t);
  }
  return quality(mesh, input, seconds);
}

// TetGen on the input as .off, with a volume bound of a regular tetrahedron of
// edge `size`: its vertex count comes out near the others'.
Row run_tetgen(const TriangleMesh& input) {
  const double size = g_size_fraction * bounding_box_diagonal(input.positions);
  const auto dir = std::filesystem::temp_directory_path() / ("bench_tetmesh_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto off = dir / "input.off";
  Geometry g;
  g.surface = to_polygon_mesh(input);
  std::ofstream(off) << write_geometry(g, Format::Off);
  std::ostringstream command;
  command << "tetgen -pq1.414a" << std::pow(size, 3) / (6 * std::sqrt(2.0)) << "Q " << off << " > /dev/null 2>&1";
  double start = now();
  const int status = std::system(command.str().c_str());
  const double seconds = seconds_since(start);
  if (status != 0) return {{"failed", 1}};
  TetMesh mesh;
  std::ifstream nodes(dir / "input.1.node"), elements(dir / "input.1.ele");
  std::size_t n = 0, dim = 0, attributes = 0, markers = 0;
  nodes >> n >> dim >> attributes >> markers;
  long base = 0;  // TetGen numbers like its input: from 0 for .off
  for (std::size_t i = 0; i < n; ++i) {
    double x, y, z, skip;
    long id;
    nodes >> id >> x >> y >> z;
    if (i == 0) base = id;
    for (std::size_t a = 0; a < attributes + markers; ++a) nodes >> skip;
    mesh.positions.push_back({x, y, z});
  }
  std::size_t tets = 0, corners = 0, region = 0;
  elements >> tets >> corners >> region;
  for (std::size_t i = 0; i < tets; ++i) {
    long id, a, b, c, d, skip;
    elements >> id >> a >> b >> c >> d;
    for (std::size_t k = 0; k < corners - 4 + region; ++k) elements >> skip;
    mesh.tets.push_back({Index(a - base), Index(b - base), Index(c - base), Index(d - base)});
  }
  std::filesystem::remove_all(dir);
  return quality(mesh, input, seconds);
}

// The fastest of up to three runs, each in its own process, for runs under
// two seconds: this machine has spells about 30% slower, and one short run
// can fall in one. The peak memory is the largest of the runs'.
// `first`: a run already made, if any.
Row fastest_of_runs(const std::function<Row()>& measure, std::optional<Row> first = std::nullopt) {
  Row best = first ? *first : in_child(measure);
  for (int run = 1; run < 3 && !best.count("failed") && best.at("seconds") < 2; ++run) {
    Row again = in_child(measure);
    if (again.count("failed")) break;
    const double peak = std::max(best.at("peak_mib"), again.at("peak_mib"));
    if (again.at("seconds") < best.at("seconds")) best = again;
    best["peak_mib"] = peak;
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  // A sphere, the elephant, and every closed model with sharp features.
  std::vector<std::string> models{"sphere.off",   "cube.off",  "cube-meshed.off", "fandisk.off",     "joint.off",
                                  "anchor.off",   "rotor.off", "couplingdown.off", "elephant.off"};
  std::vector<std::string> tools{"ours", "ours-radius", "cgal", "tetgen"};
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    auto value = [&] { return i + 1 < argc ? std::string(argv[++i]) : std::string(); };
    if (arg == "--models") models = split_list(value());
    else if (arg == "--tools") tools = split_list(value());
    else if (arg == "--topology" || arg == "--crease-distance") {
      const std::string v = value();
      if (v != "on" && v != "off") {
        std::fprintf(stderr, "%s takes on or off, got \"%s\"\n", arg.c_str(), v.c_str());
        return 2;
      }
      (arg == "--topology" ? g_topology : g_crease_distance) = v == "on";
    }
    else if (arg == "--facet-angle") {
      g_facet_angle = std::atof(value().c_str());
      if (!(g_facet_angle >= 1 && g_facet_angle <= 30)) {
        std::fprintf(stderr, "--facet-angle must be within [1, 30] degrees\n");
        return 2;
      }
    }
    else if (arg == "--size-divisor") g_size_fraction = 1.0 / std::max(1.0, std::atof(value().c_str())), g_size_divisor_given = true;
    else if (arg == "--max-vertices") g_max_vertices = std::size_t(std::max(0L, std::atol(value().c_str())));
    else {
      std::fprintf(stderr, "unknown argument %s\n", arg.c_str());
      return 2;
    }
  }
  std::vector<std::vector<std::string>> table;
  for (const auto& model : models) {
    const std::string path = shared_data_file(model, "meshes");
    const TriangleMesh input = read_triangle_mesh(path);
    std::fprintf(stderr, "%s ...\n", model.c_str());
    std::map<std::string, Row> rows;
    for (const auto& tool : tools) {
      if (tool == "ours") rows[tool] = fastest_of_runs([&] { return run_ours(input, tetmesh::SizeMeasure::edge); });
      if (tool == "ours-radius") rows[tool] = fastest_of_runs([&] { return run_ours(input, tetmesh::SizeMeasure::radius); });
      if (tool == "cgal") {
        rows[tool] = fastest_of_runs([&] { return run_cgal(input); });
        // CGAL's radii let edges grow past `size`; shrink them until its
        // longest edge is within 2% of it (three tries), for a mesh that
        // meets our criterion too.
        const double size = g_size_fraction * bounding_box_diagonal(input.positions);
        double scale = 1;
        Row matched = rows[tool];
        for (int attempt = 0; attempt < 3 && !matched.count("failed") && matched.at("max_edge") * bounding_box_diagonal(input.positions) > 1.02 * size; ++attempt) {
          scale *= size / (matched.at("max_edge") * bounding_box_diagonal(input.positions));
          matched = in_child([&] { return run_cgal(input, scale); });  // its longest edge is all a try needs
        }
        if (scale != 1) matched = fastest_of_runs([&] { return run_cgal(input, scale); }, matched);
        matched["radius_scale"] = scale;
        rows["cgal matched"] = matched;
      }
      if (tool == "tetgen") rows[tool] = fastest_of_runs([&] { return run_tetgen(input); });
    }
    const Row ours_by_edge = rows.count("ours") ? rows.at("ours") : Row{};
    const Row ours_by_radius = rows.count("ours-radius") ? rows.at("ours-radius") : Row{};
    for (const auto& [tool, r] : rows) {
      const bool is_ours = tool == "ours" || tool == "ours-radius";
      // The regular-radii CGAL run has our radius criteria; the others, our edge criterion.
      const Row& ours = tool == "cgal" ? ours_by_radius : ours_by_edge;
      const std::string name = tool == "ours"           ? "varimesh"
                               : tool == "ours-radius"  ? "varimesh, radii"
                               : tool == "cgal"         ? "CGAL Mesh_3"
                               : tool == "cgal matched" ? "CGAL, radii x" + fixed(r.count("radius_scale") ? r.at("radius_scale") : 1, 2)
                                                        : "TetGen -pq1.414a";
      if (r.count("failed")) {
        table.push_back({model, name, "failed", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-"});
        continue;
      }
      auto ratio = [&](const char* key) {
        if (is_ours || !r.count(key) || !ours.count(key)) return std::string("-");
        // Distances below a billionth of the diagonal are rounding (the cubes' flat faces): equal.
        if (std::string(key) == "hausdorff" && r.at(key) < 1e-9 && ours.at(key) < 1e-9) return std::string("=");
        return ours.at(key) > 0 ? fixed(r.at(key) / ours.at(key), 2) : std::string("-");
      };
      auto count = [&](const char* key) { return fixed(r.at(key), 0); };
      table.push_back({model, name, fixed(r.at("seconds"), 2), ratio("seconds"), fixed(r.at("peak_mib"), 0), count("vertices"), ratio("vertices"), count("boundary_vertices"),
                       count("on_creases"), count("near_creases"),
                       count("tets"), fixed(r.at("min_dihedral"), 2), fixed(r.at("max_dihedral"), 2), count("below5"),
                       count("below10"), count("below15"), fixed(r.at("mean_edge") * 1000, 1), fixed(r.at("max_edge") * 1000, 1),
                       r.count("hausdorff") ? fixed(r.at("hausdorff") * 1000, 3) : std::string("-"), ratio("hausdorff"),
                       fixed(r.at("facet_min_angle"), 1), fixed(r.at("facets_below_angle"), 1)});
    }
  }
  std::printf("Criteria: size (longest edge) = diagonal / %g, distance = diagonal / 500, tetrahedra radius-edge 2, feature angle 60,\n"
              "facets' smallest angle %g degrees (CGAL: facet_angle; ours: facet radius-edge 1 / (2 sin %g) = %.3f),\n"
              "topology %s (CGAL: facet_topology %s);\n"
              "crease edges: %s;\n",
              1 / g_size_fraction, g_facet_angle, g_facet_angle, 1 / (2 * std::sin(g_facet_angle * M_PI / 180)), g_topology ? "on" : "off",
              g_topology ? "FACET_VERTICES_ON_SAME_SURFACE_PATCH" : "FACET_VERTICES_ON_SURFACE",
              g_crease_distance ? "ours bounded by size and distance, CGAL's by size alone (CGAL 5.5 has no edge distance)"
                                : "bounded by size alone, both tools (ours: crease_approximation 0; CGAL 5.5 has no edge distance)");
  std::printf(
              "CGAL gets facet_size = size / sqrt 3 and cell_size = size sqrt 6 / 4 (radii of regular elements of edge size);\n"
              "varimesh, radii: ours with size_measure radius, those same radius bounds.\n"
              "s/ours, v/ours, H/ours: the tool's figure over ours (above 1: ours faster, leaner, closer): CGAL Mesh_3's over\n"
              "varimesh, radii (the same criteria), the shrunk CGAL's and TetGen's over varimesh (size the longest edge).\n"
              "s: the fastest of three runs for runs under 2 s, else one run; each run in its own process.\n"
              "MiB: peak of the measuring process (TetGen runs in a grandchild, so its figure is the bench's own).\n"
              "CGAL, radii x s: the same with both radii times s, so that its longest edge is within 2%% of size.\n"
              "mean and max edge: over the six edges of every tetrahedron (size is %.1f); Hausdorff: boundary to input\n"
              "(H/ours \"=\": both below 1e-9 of the diagonal, rounding);\n"
              "all three per mille of the diagonal.\n"
              "facet min°: the smallest angle of a boundary facet; %% < bound: the boundary facets with one under the facet angle.\n"
              "on creases: boundary vertices on the input's sharp edges (normals more than 60° apart); near creases: the other\n"
              "boundary vertices nearer a sharp edge than 0.4 x size.\n\n",
              1000 * g_size_fraction);
  print_table({"model", "tool", "s", "s/ours", "MiB", "vertices", "v/ours", "on boundary", "on creases", "near creases", "tets", "min dih", "max dih", "<5", "<10", "<15",
               "mean edge ‰", "max edge ‰", "Hausdorff ‰", "H/ours", "facet min°", "% < bound"},
              table);
  return 0;
}
