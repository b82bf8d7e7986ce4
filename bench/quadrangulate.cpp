// bench_quadrangulate: this project's automatic quadrangulation against Gmsh's
// quad remeshing of the same surface, on bunny, fandisk, a genus-1 and a
// genus-2 model and a smooth head, at about 1,000 and 5,000 quads.
//
// usage: bench_quadrangulate [--models a.off,b.obj] [--quads 1000,5000] [--tools ours,gmsh] [--subdivide LEVELS]
//        (--subdivide: each model split 1:4 that many times first, e.g. 2 for the
//        bunny at 1.1M triangles)
//
// Gmsh (Debian `gmsh`) runs as a command on an STL of the input: classify the
// surfaces (40 degrees), create a geometry from them, mesh with
// Frontal-Delaunay (its "Frontal-Delaunay for quads" crashes on these
// discrete surfaces in 4.8), recombine (Blossom) and subdivide into all
// quads, with a mesh size twice the quad edge asked for (the subdivision
// halves it). Its run is timed from this program, the reading of its output
// excluded.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <unistd.h>

#include "bench_common.h"
#include "common/progress.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/io.h"
#include "mesh/statistics.h"
#include "mesh/vector_math.h"
#include "quadrangulate/quadrangulate.h"

using namespace varimesh;
using namespace varimesh::bench;
namespace vq = varimesh::quadrangulate;

namespace {

SurfaceStatistics statistics_of(const PolygonMesh& mesh) {
  NullProgress progress;
  StatisticsOptions options;
  options.self_intersections = false;
  return surface_statistics(mesh, options, progress);
}

// The figures both tools are judged by, from the tiling alone.
Row quality(const PolygonMesh& tiling, const TriangleMesh& input, double seconds) {
  Row r;
  r["seconds"] = seconds;
  const vq::TilingStatistics s = vq::tiling_statistics(tiling);
  const double faces = double(tiling.face_count());
  r["faces"] = faces;
  r["quad_fraction"] = faces > 0 && s.faces_by_degree.count(4) ? double(s.faces_by_degree.at(4)) / faces : 0;
  double irregular = double(s.boundary_irregular);
  for (const auto& [valence, count] : s.irregular_by_valence) irregular += double(count);
  r["irregular_per_1000"] = faces > 0 ? 1000 * irregular / faces : 0;
  r["angle_mean"] = s.angle_deviation_mean;
  r["degenerate"] = double(s.degenerate_faces);
  // Share of quad corners within [80, 100] degrees.
  std::size_t corners = 0, good = 0;
  for (std::size_t f = 0; f < tiling.face_count(); ++f) {
    if (tiling.degree(f) != 4) continue;
    const Index* v = tiling.face(f);
    for (int i = 0; i < 4; ++i) {
      const Point3& p = tiling.positions[v[i]];
      const Vector3 a = sub(tiling.positions[v[(i + 1) % 4]], p), b = sub(tiling.positions[v[(i + 3) % 4]], p);
      const double angle = std::atan2(norm(cross(a, b)), dot(a, b)) * 180 / std::numbers::pi;
      ++corners;
      good += angle >= 80 && angle <= 100;
    }
  }
  r["corners_80_100"] = corners > 0 ? double(good) / double(corners) : 0;
  const SurfaceStatistics output = statistics_of(tiling), original = statistics_of(to_polygon_mesh(input));
  r["same_topology"] = output.euler_characteristic == original.euler_characteristic &&
                       output.connected_components == original.connected_components;
  NullProgress progress;
  const double diagonal = bounding_box_diagonal(input.positions);
  r["hausdorff"] = faces > 0 ? surface_distance(triangulate(tiling), input, progress).hausdorff() / diagonal : INFINITY;
  return r;
}

Row run_ours(const TriangleMesh& input, std::size_t quads) {
  vq::QuadrangulateOptions options;
  options.mode = vq::QuadrangulateOptions::Mode::Automatic;
  options.target_quads = quads;
  NullProgress progress;
  const double start = now();
  vq::Quadrangulation q = vq::quadrangulate(input, options, progress);
  const double seconds = seconds_since(start);
  Row r = quality(q.tiling, input, seconds);
  r["singularities"] = double(q.singularities);
  return r;
}

// Reads the quads and triangles of a Gmsh 2.2 ASCII .msh file.
PolygonMesh read_msh2(const std::filesystem::path& path) {
  std::ifstream in(path);
  PolygonMesh mesh;
  std::map<long, Index> node_index;
  for (std::string line; std::getline(in, line);) {
    if (line == "$Nodes") {
      std::size_t n;
      in >> n;
      for (std::size_t i = 0; i < n; ++i) {
        long id;
        double x, y, z;
        in >> id >> x >> y >> z;
        node_index[id] = Index(mesh.positions.size());
        mesh.positions.push_back({x, y, z});
      }
    } else if (line == "$Elements") {
      std::size_t n;
      in >> n;
      std::getline(in, line);
      for (std::size_t i = 0; i < n; ++i) {
        std::getline(in, line);
        std::istringstream element(line);
        long id, type, tags;
        element >> id >> type >> tags;
        for (long t = 0; t < tags; ++t) element >> id;
        const int corners = type == 2 ? 3 : type == 3 ? 4 : 0;
        if (corners == 0) continue;
        std::vector<Index> face;
        for (int k = 0; k < corners; ++k) {
          long node;
          element >> node;
          face.push_back(node_index.at(node));
        }
        mesh.add_face(face.data(), face.size());
      }
    }
  }
  // Keep only the nodes faces use.
  std::vector<Index> remap(mesh.positions.size(), -1);
  PolygonMesh compact;
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    std::vector<Index> face;
    for (std::size_t i = 0; i < mesh.degree(f); ++i) {
      Index v = mesh.face(f)[i];
      if (remap[v] < 0) remap[v] = Index(compact.positions.size()), compact.positions.push_back(mesh.positions[v]);
      face.push_back(remap[v]);
    }
    compact.add_face(face.data(), face.size());
  }
  return compact;
}

Row run_gmsh(const TriangleMesh& input, std::size_t quads) {
  const auto dir = std::filesystem::temp_directory_path() / ("bench_quadrangulate_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  Geometry g;
  g.surface = to_polygon_mesh(input);
  std::ofstream(dir / "input.stl") << write_geometry(g, Format::Stl);
  const double size = 2 * std::sqrt(statistics_of(to_polygon_mesh(input)).area / double(quads));
  std::ofstream(dir / "remesh.geo") << "Merge \"input.stl\";\n"
                                       "ClassifySurfaces{40 * Pi / 180, 1, 1, Pi};\n"
                                       "CreateGeometry;\n"
                                       "Mesh.Algorithm = 6;\n"
                                       "Mesh.RecombineAll = 1;\n"
                                       "Mesh.RecombinationAlgorithm = 1;\n"
                                       "Mesh.SubdivisionAlgorithm = 1;\n"
                                       "Mesh.MeshSizeMin = "
                                    << size << ";\nMesh.MeshSizeMax = " << size
                                    << ";\nMesh.MshFileVersion = 2.2;\n"
                                       "Mesh 2;\n"
                                       "Save \"output.msh\";\n";
  const std::string command = "cd " + dir.string() + " && timeout 600 gmsh -nopopup -0 remesh.geo > gmsh.log 2>&1";
  const double start = now();
  const int status = std::system(command.c_str());
  const double seconds = seconds_since(start);
  if (status != 0 || !std::filesystem::exists(dir / "output.msh")) {
    std::filesystem::remove_all(dir);
    return {{"failed", 1}};
  }
  PolygonMesh tiling = read_msh2(dir / "output.msh");
  std::filesystem::remove_all(dir);
  if (tiling.face_count() == 0) return {{"failed", 1}};
  // Gmsh 4.8 sometimes writes vertices at 1e21 (a failed reparameterisation
  // of a classified patch) and says nothing: that output is a failure too.
  Point3 lo = input.positions[0], hi = lo;
  for (const Point3& p : input.positions)
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], p[k]), hi[k] = std::max(hi[k], p[k]);
  const double margin = bounding_box_diagonal(input.positions);
  for (const Point3& p : tiling.positions)
    for (int k = 0; k < 3; ++k)
      if (!(p[k] > lo[k] - margin && p[k] < hi[k] + margin)) return {{"failed", 2}};
  return quality(tiling, input, seconds);
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> models{"bunny.off", "fandisk.off", "rocker-arm.obj", "eight.off", "decimated-max.obj"};
  std::vector<std::string> sizes{"1000", "5000"};
  std::vector<std::string> tools{"ours", "gmsh"};
  int subdivisions = 0;
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    auto value = [&] { return i + 1 < argc ? std::string(argv[++i]) : std::string(); };
    if (arg == "--models") models = split_list(value());
    else if (arg == "--quads") sizes = split_list(value());
    else if (arg == "--tools") tools = split_list(value());
    else if (arg == "--subdivide") subdivisions = std::atoi(value().c_str());
    else {
      std::fprintf(stderr, "unknown argument %s\n", arg.c_str());
      return 2;
    }
  }
  std::vector<std::vector<std::string>> table;
  for (const auto& model : models) {
    const std::string path = shared_data_file(model, "meshes");
    TriangleMesh input = read_triangle_mesh(path);
    for (int level = 0; level < subdivisions; ++level) input = subdivide(input);
    const std::string name = subdivisions > 0 ? model + " (" + std::to_string(input.triangles.size()) + " tri.)" : model;
    for (const auto& size : sizes) {
      const std::size_t quads = std::stoul(size);
      std::fprintf(stderr, "%s at %zu quads ...\n", name.c_str(), quads);
      std::map<std::string, Row> rows;
      for (const auto& tool : tools) {
        if (tool == "ours") rows[tool] = in_child([&] { return run_ours(input, quads); });
        if (tool == "gmsh") rows[tool] = in_child([&] { return run_gmsh(input, quads); });
      }
      const Row ours = rows.count("ours") ? rows.at("ours") : Row{};
      for (const auto& [tool, r] : rows) {
        const std::string tool_name = tool == "ours" ? "varimesh auto" : "Gmsh 4.8 recombine";
        if (r.count("failed")) {
          table.push_back({name, size, tool_name, r.at("failed") == 2 ? "garbage" : "failed", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-"});
          continue;
        }
        auto ratio = [&](const char* key) {
          return tool == "ours" || !ours.count(key) || !(ours.at(key) > 0) ? std::string("-") : fixed(r.at(key) / ours.at(key), 2);
        };
        table.push_back({name, size, tool_name, fixed(r.at("seconds"), 2), ratio("seconds"), fixed(r.at("peak_mib"), 0),
                         fixed(r.at("faces"), 0), fixed(100 * r.at("quad_fraction"), 2), fixed(r.at("irregular_per_1000"), 1),
                         ratio("irregular_per_1000"), fixed(r.at("angle_mean"), 2), fixed(100 * r.at("corners_80_100"), 1),
                         fixed(100 * r.at("hausdorff"), 3), ratio("hausdorff"), fixed(r.at("degenerate"), 0),
                         r.at("same_topology") > 0 ? "yes" : "no"});
      }
    }
  }
  std::printf("Automatic quad remeshing at about the quads asked for. s/ours, irr/ours, H/ours: the tool's figure over ours\n"
              "(above 1: ours faster, more regular, closer). irr/1000: irregular vertices per 1,000 faces; angle: mean |corner - 90|\n"
              "in degrees; 80-100: share of quad corners within [80, 100] degrees; H: symmetric Hausdorff distance to the input,\n"
              "%% of the bbox diagonal; degen.: faces with zero area or a corner turning the wrong way; topology: Euler\n"
              "characteristic and components equal to the input's. MiB: peak of the measuring process (Gmsh runs in a\n"
              "grandchild, so its figure is the bench's own). failed: the tool crashed or wrote nothing; garbage: it wrote\n"
              "vertices far outside the input's bounding box.\n\n");
  print_table({"model", "quads", "tool", "s", "s/ours", "MiB", "faces", "quads %", "irr/1000", "irr/ours", "angle", "80-100 %",
               "H %", "H/ours", "degen.", "topology"},
              table);
  return 0;
}
