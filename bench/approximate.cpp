// bench/approximate: this project's VSA against CGAL's
// Surface_mesh_approximation::approximate_triangle_mesh (same k, L2,1, same
// iteration count) and against Garland-Heckbert edge collapse to the same
// vertex count. Each measurement runs in its own child process so its peak
// memory is its own; energies and distances are measured by the same code.
// A second table runs ours again with the economy stage (meshing.economy),
// then with the economy and the vertex fitting (meshing.fit_vertices, the
// same vertex count), and compares both with QEM at that vertex count.
//
// usage: bench_approximate [--iterations N] [--subdivide LEVELS] [--repeat N] [--k K ...] model.off ...
//        (no models: bunny, fandisk, elephant and armadillo from ../shared/data/meshes,
//         then the CAD parts anchor, joint, rotor, couplingdown)
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_approximation/approximate_triangle_mesh.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/Count_stop_predicate.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/GarlandHeckbert_plane_policies.h>
#include <CGAL/Surface_mesh_simplification/edge_collapse.h>

#include <cstdio>
#include <cstring>
#include <filesystem>

#include "approximate/approximate.h"
#include "bench_common.h"
#include "cgal_convert.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/statistics.h"

using namespace varimesh;
using namespace varimesh::bench;
namespace va = varimesh::approximate;
namespace VSA = CGAL::Surface_mesh_approximation;
namespace SMS = CGAL::Surface_mesh_simplification;

using Kernel = CGAL::Simple_cartesian<double>;
using SurfaceMesh = CGAL::Surface_mesh<Kernel::Point_3>;

namespace {

// Quality figures of an output surface, against the input.
void measure_output(const TriangleMesh& output, const TriangleMesh& input, double diagonal, Row& row) {
  NullProgress progress;
  SurfaceStatistics s = surface_statistics(to_polygon_mesh(output), {.self_intersections = false}, progress);
  SurfaceDistance d = surface_distance(output, input, progress);
  row["vertices"] = double(s.vertices);
  row["faces"] = double(s.faces);
  row["hausdorff"] = d.hausdorff() / diagonal;
  row["mean_distance"] = d.mean() / diagonal;
  row["closed"] = s.closed;
  row["manifold"] = s.manifold;
}

// Runs `tool` at least `repeat` times, and on until the runs add up to a
// second (at most 200 runs), and keeps the fastest run's seconds. The first
// run in a fresh process also pays for cold caches and page faults; jobs of a
// few milliseconds need many runs before one escapes this shared machine's
// noise (a 5 ms job measured 0.005 to 0.007 s in best-of-5 runs).
template <typename Tool>
double best_seconds(int repeat, Tool&& tool) {
  double best = INFINITY, total = 0;
  for (int r = 0; r < repeat || (total < 1.0 && r < 200); ++r) {
    double start = now();
    tool();
    const double seconds = seconds_since(start);
    best = std::min(best, seconds);
    total += seconds;
  }
  return best;
}

Row run_ours(const TriangleMesh& mesh, std::size_t k, int iterations, double diagonal, double tolerance, int repeat,
             bool economy = false, bool fit_vertices = false) {
  va::ApproximateOptions o;
  o.meshing.economy = economy;
  o.meshing.fit_vertices = fit_vertices;
  if (tolerance > 0) o.meshing.chord_tolerance = tolerance;
  o.partition.proxies = k;
  o.partition.max_iterations = iterations;
  o.partition.convergence = 0;
  if (const char* placement = std::getenv("VARIMESH_ANCHORS"); placement && std::string(placement) == "vertex")
    o.meshing.anchor_placement = va::MeshingOptions::AnchorPlacement::InputVertex;
  NullProgress progress;
  va::Approximation a;
  double seconds = best_seconds(repeat, [&] { a = va::approximate(mesh, o, progress); });
  Row row{{"seconds", seconds}, {"iterations", double(a.partition.iterations)}};
  row["energy"] = va::partition_energy(mesh, a.partition.face_label, va::Metric::L21);
  measure_output(triangulate(a.meshing->mesh), mesh, diagonal, row);
  return row;
}

Row run_cgal_vsa(const TriangleMesh& mesh, std::size_t k, int iterations, double diagonal, int repeat) {
  SurfaceMesh sm = to_cgal<Kernel::Point_3>(mesh);
  auto proxy_map = sm.add_property_map<SurfaceMesh::Face_index, std::size_t>("f:proxy", 0).first;
  std::vector<Kernel::Point_3> anchors;
  std::vector<std::array<std::size_t, 3>> triangles;
  double seconds = best_seconds(repeat, [&] {
    anchors.clear();
    triangles.clear();
    VSA::approximate_triangle_mesh(sm, CGAL::parameters::verbose_level(VSA::SILENT)
                                           .max_number_of_proxies(k)
                                           .number_of_iterations(std::size_t(iterations))
                                           .face_proxy_map(proxy_map)
                                           .anchors(std::back_inserter(anchors))
                                           .triangles(std::back_inserter(triangles)));
  });
  Row row{{"seconds", seconds}};
  std::vector<Index> labels;
  for (auto f : sm.faces()) labels.push_back(Index(proxy_map[f]));
  row["energy"] = va::partition_energy(mesh, labels, va::Metric::L21);
  TriangleMesh out;
  for (const auto& p : anchors) out.positions.push_back({p.x(), p.y(), p.z()});
  for (const auto& t : triangles) out.triangles.push_back({Index(t[0]), Index(t[1]), Index(t[2])});
  measure_output(out, mesh, diagonal, row);
  return row;
}

Row run_qem(const TriangleMesh& mesh, double target_vertices, double diagonal) {
  SurfaceMesh sm = to_cgal<Kernel::Point_3>(mesh);
  long euler = long(sm.number_of_vertices()) - long(sm.number_of_edges()) + long(sm.number_of_faces());
  // A closed triangle mesh has E = 3 (V - χ).
  auto target_edges = std::size_t(std::max(6.0, 3.0 * (target_vertices - double(euler))));
  SMS::Count_stop_predicate<SurfaceMesh> stop(target_edges);
  SMS::GarlandHeckbert_plane_policies<SurfaceMesh, Kernel> policies(sm);
  double start = now();
  SMS::edge_collapse(sm, stop, CGAL::parameters::get_cost(policies.get_cost()).get_placement(policies.get_placement()));
  Row row{{"seconds", seconds_since(start)}};
  sm.collect_garbage();
  measure_output(from_cgal(sm), mesh, diagonal, row);
  return row;
}

double diagonal_of(const TriangleMesh& m) {
  NullProgress progress;
  return surface_statistics(to_polygon_mesh(m), {.self_intersections = false}, progress).bbox_diagonal;
}

}  // namespace

int main(int argc, char** argv) {
  int iterations = 20, subdivisions = 0, repeat = 3;
  double tolerance = 0;  // 0: the library's default
  std::vector<std::size_t> ks;
  std::vector<std::string> models;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--iterations") && i + 1 < argc) iterations = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--subdivide") && i + 1 < argc) subdivisions = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--k") && i + 1 < argc) ks.push_back(std::size_t(std::atol(argv[++i])));
    else if (!std::strcmp(argv[i], "--tolerance") && i + 1 < argc) tolerance = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--repeat") && i + 1 < argc) repeat = std::max(1, std::atoi(argv[++i]));
    else models.push_back(shared_data_file(argv[i], "meshes"));
  }
  if (ks.empty()) ks = {50, 200, 1000};
  if (models.empty())
    for (const char* name : {"bunny.off", "fandisk.off", "elephant.off", "armadillo.off", "anchor_dense.off",
                             "joint.off", "rotor.off", "couplingdown.off"})
      models.push_back(shared_data_file(name, "meshes"));

  std::vector<std::vector<std::string>> table, economy_table;
  for (const auto& path : models) {
    TriangleMesh mesh = read_triangle_mesh(path);
    for (int s = 0; s < subdivisions; ++s) mesh = subdivide(mesh);
    const double diagonal = diagonal_of(mesh);
    std::string name = std::filesystem::path(path).stem().string();
    for (std::size_t k : ks) {
      if (k * 3 > mesh.triangles.size()) continue;
      Row ours = in_child([&] { return run_ours(mesh, k, iterations, diagonal, tolerance, repeat); });
      Row cgal = in_child([&] { return run_cgal_vsa(mesh, k, iterations, diagonal, repeat); });
      Row qem = in_child([&] { return run_qem(mesh, ours["vertices"], diagonal); });
      auto cell = [](const Row& r, const char* key, int decimals) {
        return r.count("failed") ? std::string("fail") : fixed(r.at(key), decimals);
      };
      auto significant = [](const Row& r, const char* key) {
        if (r.count("failed")) return std::string("fail");
        char text[32];
        std::snprintf(text, sizeof text, "%.4g", r.at(key));
        return std::string(text);
      };
      auto ratio = [](const Row& a, const Row& b, const char* key, int decimals = 2) {
        return a.count("failed") || b.count("failed") || !(b.at(key) > 0) ? std::string("-")
                                                                          : fixed(a.at(key) / b.at(key), decimals);
      };
      auto flags = [](const Row& r) {
        if (r.count("failed")) return std::string("fail");
        return std::string(r.at("closed") > 0 ? "C" : "-") + (r.at("manifold") > 0 ? "M" : "-");
      };
      table.push_back({name, std::to_string(mesh.triangles.size()), std::to_string(k),
                       cell(ours, "seconds", 3), cell(cgal, "seconds", 3), ratio(cgal, ours, "seconds"),
                       cell(ours, "peak_mib", 0), cell(cgal, "peak_mib", 0),
                       significant(ours, "energy"), significant(cgal, "energy"), ratio(ours, cgal, "energy", 3),
                       cell(ours, "hausdorff", 4), cell(cgal, "hausdorff", 4), ratio(ours, cgal, "hausdorff"),
                       cell(ours, "vertices", 0), cell(qem, "vertices", 0), cell(qem, "hausdorff", 4),
                       ratio(ours, qem, "hausdorff"), flags(ours), flags(cgal)});
      Row lean = in_child([&] { return run_ours(mesh, k, iterations, diagonal, tolerance, repeat, true); });
      Row fitted = in_child([&] { return run_ours(mesh, k, iterations, diagonal, tolerance, repeat, true, true); });
      Row lean_qem = in_child([&] { return run_qem(mesh, lean["vertices"], diagonal); });
      economy_table.push_back({name, std::to_string(mesh.triangles.size()), std::to_string(k), cell(ours, "vertices", 0),
                               cell(ours, "hausdorff", 4), cell(lean, "vertices", 0), cell(lean, "hausdorff", 4),
                               cell(lean, "seconds", 3), ratio(lean, ours, "seconds"), cell(lean_qem, "hausdorff", 4),
                               ratio(lean, lean_qem, "hausdorff"), flags(lean), cell(fitted, "hausdorff", 5),
                               ratio(fitted, lean_qem, "hausdorff"), significant(lean, "mean_distance"),
                               significant(fitted, "mean_distance"), cell(fitted, "seconds", 3),
                               ratio(fitted, lean, "seconds"), flags(fitted)});
      std::fprintf(stderr, "done %s k=%zu\n", name.c_str(), k);
    }
  }
  std::printf("VSA, L2,1, %d iterations. Times in seconds (fastest of at least %d runs, and of a second of runs, in the measuring process),\n"
              "memory in MiB (peak RSS of the measuring process),\n"
              "Hausdorff = symmetric, sampled, relative to the input bbox diagonal. Flags: C closed, M manifold.\n\n",
              iterations, repeat);
  print_table({"model", "faces", "k", "ours s", "CGAL s", "CGAL/ours", "ours MiB", "CGAL MiB", "ours E", "CGAL E",
               "E ours/CGAL", "ours H", "CGAL H", "H ours/CGAL", "ours V", "QEM V", "QEM H", "H ours/QEM",
               "ours", "CGAL"},
              table);
  std::printf("\nWith economy (vertices the chord tolerance does not need removed after meshing), and with economy and\n"
              "vertex fitting (fit: the same vertices moved off the surface, core/approximate/fitting.h), against QEM at the\n"
              "economy's vertex count.\n"
              "mean: the mean symmetric distance, relative to the diagonal:\n\n");
  print_table({"model", "faces", "k", "ours V", "ours H", "econ V", "econ H", "econ s", "econ s/ours s", "QEM H", "H econ/QEM", "econ",
               "fit H", "H fit/QEM", "econ mean", "fit mean", "fit s", "fit s/econ s", "fit"},
              economy_table);
  return 0;
}
