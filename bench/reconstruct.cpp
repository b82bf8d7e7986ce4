// bench/reconstruct: this project's reconstruction from unoriented points
// against CGAL's Poisson surface reconstruction given
//   (a) the true normals,
//   (b) jet-estimated normals oriented by a minimum spanning tree,
//   (c) VCM-estimated normals oriented by a minimum spanning tree,
// on point sets sampled by area from closed models (seeded, optionally with
// Gaussian noise) and on the real point sets of ../shared/data/points. Every
// measurement runs in its own child process, for its own peak memory; every
// figure is measured by the same code for every tool. Surfaces are meshed with
// the same criteria (CGAL Poisson's defaults: angle 20, radius 30 and distance
// 0.375 average spacings).
//
// usage: bench_reconstruct [--sizes 2000,20000] [--noise 0.005] [--large 250000]
//                          [--models a.off,b.obj] [--points a.xyz,b.ply] [--tools ours,a,b,c]
#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Search_traits_adapter.h>
#include <CGAL/compute_average_spacing.h>
#include <CGAL/jet_estimate_normals.h>
#include <CGAL/mst_orient_normals.h>
#include <CGAL/poisson_surface_reconstruction.h>
#include <CGAL/property_map.h>
#include <CGAL/vcm_estimate_normals.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <sstream>

#include "bench_common.h"
#include "cgal_convert.h"
#include "mesh/convert.h"
#include "mesh/distance.h"
#include "mesh/io.h"
#include "mesh/statistics.h"
#include "mesh/vector_math.h"
#include "reconstruct/reconstruct.h"

using namespace varimesh;
using namespace varimesh::bench;
namespace vr = varimesh::reconstruct;

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using KPoint = Kernel::Point_3;
using KVector = Kernel::Vector_3;
using CgalMesh = CGAL::Surface_mesh<KPoint>;
using PointWithNormal = std::pair<KPoint, KVector>;
using PointOf = CGAL::First_of_pair_property_map<PointWithNormal>;
using NormalOf = CGAL::Second_of_pair_property_map<PointWithNormal>;

namespace {

// One input: points (with their true normals when known), and the surface they
// were sampled from when there is one.
struct Case {
  std::string name;
  PointSet points;
  std::optional<TriangleMesh> reference;
  double diagonal = 1;
};

// `count` points uniformly by area, each with its triangle's normal, moved by
// isotropic Gaussian noise of standard deviation `sigma`.
PointSet sample_by_area(const TriangleMesh& mesh, std::size_t count, double sigma, unsigned seed) {
  std::vector<double> cumulative;
  double total = 0;
  for (const auto& t : mesh.triangles) {
    total += 0.5 * norm(cross(sub(mesh.positions[t[1]], mesh.positions[t[0]]), sub(mesh.positions[t[2]], mesh.positions[t[0]])));
    cumulative.push_back(total);
  }
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  std::normal_distribution<double> gauss(0, sigma > 0 ? sigma : 1);
  PointSet out;
  for (std::size_t i = 0; i < count; ++i) {
    std::size_t f = std::size_t(std::upper_bound(cumulative.begin(), cumulative.end(), unit(rng) * total) - cumulative.begin());
    f = std::min(f, mesh.triangles.size() - 1);
    const auto& t = mesh.triangles[f];
    double r1 = std::sqrt(unit(rng)), r2 = unit(rng);
    const Point3 &a = mesh.positions[t[0]], &b = mesh.positions[t[1]], &c = mesh.positions[t[2]];
    Point3 p = add(add(scale(a, 1 - r1), scale(b, r1 * (1 - r2))), scale(c, r1 * r2));
    if (sigma > 0)
      for (double& x : p) x += gauss(rng);
    out.positions.push_back(p);
    out.normals.push_back(normalized(cross(sub(b, a), sub(c, a)), {0, 0, 1}));
  }
  return out;
}

// The true normal near any point: the closest reference triangle's, or the
// nearest input point's when there is no reference surface.
class NormalOracle {
 public:
  explicit NormalOracle(const Case& c) {
    if (c.reference) {
      mesh_ = to_cgal<KPoint>(*c.reference);
      tree_ = std::make_unique<FaceTree>(faces(mesh_).first, faces(mesh_).second, mesh_);
      tree_->accelerate_distance_queries();
      for (const auto& t : c.reference->triangles) {
        const auto& p = c.reference->positions;
        face_normal_.push_back(normalized(cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]])), {0, 0, 1}));
      }
    } else {
      points_ = c.points.positions;
      normals_ = c.points.normals;
      for (const auto& p : points_) kpoints_.emplace_back(p[0], p[1], p[2]);
      ids_.resize(points_.size());
      for (std::size_t i = 0; i < ids_.size(); ++i) ids_[i] = i;
      point_tree_ = std::make_unique<PointTree>(ids_.begin(), ids_.end(), PointTree::Splitter(),
                                                PointTraits(PointMap(kpoints_.data())));
      point_tree_->build();
    }
  }
  bool has_normals() const { return !face_normal_.empty() || !normals_.empty(); }

  Vector3 normal_at(const Point3& p) const {
    if (tree_) return face_normal_[tree_->closest_point_and_primitive(KPoint(p[0], p[1], p[2])).second.idx()];
    return normals_[nearest(p).first];
  }
  // Distance to the nearest input point (when there is no reference surface).
  double point_distance(const Point3& p) const { return nearest(p).second; }

 private:
  using FacePrimitive = CGAL::AABB_face_graph_triangle_primitive<CgalMesh>;
  using FaceTree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, FacePrimitive>>;
  using PointMap = CGAL::Pointer_property_map<KPoint>::type;
  using PointTraits = CGAL::Search_traits_adapter<std::size_t, PointMap, CGAL::Search_traits_3<Kernel>>;
  using PointSearch = CGAL::Orthogonal_k_neighbor_search<PointTraits>;
  using PointTree = PointSearch::Tree;

  std::pair<std::size_t, double> nearest(const Point3& p) const {
    PointSearch search(*point_tree_, KPoint(p[0], p[1], p[2]), 1, 0, true,
                       PointSearch::Distance(PointMap(const_cast<KPoint*>(kpoints_.data()))));
    auto it = search.begin();
    return {it->first, std::sqrt(it->second)};
  }

  CgalMesh mesh_;
  std::unique_ptr<FaceTree> tree_;
  std::vector<Vector3> face_normal_;
  std::vector<Point3> points_;
  std::vector<Vector3> normals_;
  std::vector<KPoint> kpoints_;
  std::vector<std::size_t> ids_;
  std::unique_ptr<PointTree> point_tree_;
};

// Accuracy of a reconstruction: surface figures, distances, normal agreement.
void measure(const Case& c, const TriangleMesh& surface, const PointSet& oriented, Row& row) {
  NullProgress progress;
  if (surface.triangles.empty()) {
    row["failed"] = 1;
    return;
  }
  SurfaceStatistics s = surface_statistics(to_polygon_mesh(surface), {.self_intersections = false}, progress);
  row["vertices"] = double(s.vertices);
  row["closed"] = s.closed && s.manifold;
  row["genus"] = s.genus ? double(*s.genus) : -1;
  row["components"] = double(s.connected_components);
  NormalOracle oracle(c);
  if (c.reference) {
    SurfaceDistance d = surface_distance(surface, *c.reference, progress);
    row["chamfer"] = d.mean() / c.diagonal;
    row["hausdorff"] = d.hausdorff() / c.diagonal;
  } else {
    // No reference surface: the input points stand in for it.
    PointDistance to_surface = varimesh::point_distance(c.points.positions, surface, progress);
    double sum = 0, worst = 0;
    std::size_t samples = 0;
    auto sample = [&](const Point3& p) {
      double d = oracle.point_distance(p);
      sum += d, worst = std::max(worst, d), ++samples;
    };
    for (const auto& p : surface.positions) sample(p);
    for (const auto& t : surface.triangles)
      sample(scale(add(add(surface.positions[t[0]], surface.positions[t[1]]), surface.positions[t[2]]), 1.0 / 3));
    row["chamfer"] = 0.5 * (to_surface.mean + sum / double(samples)) / c.diagonal;
    row["hausdorff"] = std::max(to_surface.max, worst) / c.diagonal;
  }
  if (!oracle.has_normals()) return;
  const double cos30 = std::cos(30.0 * M_PI / 180);
  double agreeing = 0, total = 0;
  for (const auto& t : surface.triangles) {
    const Point3 &a = surface.positions[t[0]], &b = surface.positions[t[1]], &cc = surface.positions[t[2]];
    Vector3 n = cross(sub(b, a), sub(cc, a));
    double area = norm(n);
    if (!(area > 0)) continue;
    Vector3 truth = oracle.normal_at(scale(add(add(a, b), cc), 1.0 / 3));
    total += area;
    if (dot(n, truth) / area >= cos30) agreeing += area;
  }
  row["normal_consistency"] = total > 0 ? agreeing / total : 0;
  if (!oriented.has_normals()) return;
  std::size_t wrong = 0;
  double angles = 0;
  for (std::size_t i = 0; i < oriented.size(); ++i) {
    const double cosine = dot(oriented.normals[i], oracle.normal_at(oriented.positions[i]));
    if (cosine < 0) ++wrong;
    angles += std::acos(std::clamp(std::abs(cosine), 0.0, 1.0)) * 180 / M_PI;
  }
  row["wrong_orientation"] = double(wrong) / double(oriented.size());
  row["normal_angle"] = angles / double(oriented.size());
}

Row run_ours(const Case& c) {
  PointSet unoriented;
  unoriented.positions = c.points.positions;
  NullProgress progress;
  double start = now();
  vr::Reconstruction r = vr::reconstruct(unoriented, vr::ReconstructOptions{}, progress);
  Row row{{"seconds", seconds_since(start)}, {"unknowns", double(r.distinct_points + r.sphere_points + r.steiner_points)}};
  row["marching_fallback"] = r.contouring == vr::Contouring::marching_tetrahedra;
  row["denoised"] = r.denoised;
  measure(c, r.surface, r.oriented_points, row);
  return row;
}

enum class Normals { True, JetMst, VcmMst };

Row run_poisson(const Case& c, Normals normals) {
  std::vector<PointWithNormal> points;
  points.reserve(c.points.size());
  for (std::size_t i = 0; i < c.points.size(); ++i) {
    const Point3& p = c.points.positions[i];
    Vector3 n = normals == Normals::True ? c.points.normals[i] : Vector3{0, 0, 0};
    points.push_back({KPoint(p[0], p[1], p[2]), KVector(n[0], n[1], n[2])});
  }
  const auto params = CGAL::parameters::point_map(PointOf()).normal_map(NormalOf());
  constexpr unsigned kNeighbours = 18;  // CGAL's examples' choice for jet fitting and MST orientation
  double start = now();
  double spacing = CGAL::compute_average_spacing<CGAL::Parallel_if_available_tag>(points, 6, params);
  if (normals == Normals::JetMst) {
    CGAL::jet_estimate_normals<CGAL::Parallel_if_available_tag>(points, kNeighbours, params);
    CGAL::mst_orient_normals(points, kNeighbours, params);
  } else if (normals == Normals::VcmMst) {
    // Offset radius of a few spacings (larger than the noise, smaller than
    // features), convolution over a ball of two spacings. (The overload that
    // convolves over k neighbours gave tangent directions here.)
    CGAL::vcm_estimate_normals(points, 4 * spacing, 2 * spacing, params);
    CGAL::mst_orient_normals(points, kNeighbours, params);
  }
  CgalMesh output;
  bool ok = CGAL::poisson_surface_reconstruction_delaunay(points.begin(), points.end(), PointOf(), NormalOf(), output, spacing);
  Row row{{"seconds", seconds_since(start)}};
  if (!ok) {
    row["failed"] = 1;
    return row;
  }
  PointSet oriented;
  if (normals != Normals::True) {
    for (const auto& [p, n] : points) {
      oriented.positions.push_back({p.x(), p.y(), p.z()});
      oriented.normals.push_back(normalized(Vector3{n.x(), n.y(), n.z()}, {0, 0, 1}));
    }
  }
  measure(c, from_cgal(output), oriented, row);
  return row;
}

PointSet read_points(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  Geometry g = read_geometry(bytes);
  PointSet p;
  p.positions = g.surface.positions;
  if (g.surface.vertex_normals.size() == p.positions.size()) p.normals = g.surface.vertex_normals;
  for (auto& n : p.normals) n = normalized(n, {0, 0, 1});
  return p;
}

std::string percent(const Row& r, const char* key) {
  auto it = r.find(key);
  return it == r.end() ? "-" : fixed(100 * it->second, 2);
}
std::string scientific(const Row& r, const char* key) {
  auto it = r.find(key);
  if (it == r.end()) return "-";
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.2e", it->second);
  return buffer;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::size_t> sizes{2000, 20000};
  double noise = 0.005;
  std::size_t large = 0;
  std::vector<std::string> models{"bunny.off", "elephant.off", "rocker-arm.obj", "fertility.off", "knot.off", "decimated-max.obj"};
  std::vector<std::string> point_files{"kitten.xyz", "oni.pwn", "hippo1.ply", "cube.pwn"};
  std::vector<std::string> tools{"ours", "a", "b", "c"};
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    auto value = [&] { return i + 1 < argc ? std::string(argv[++i]) : std::string(); };
    if (arg == "--sizes") {
      sizes.clear();
      for (const auto& s : split_list(value())) sizes.push_back(std::stoul(s));
    } else if (arg == "--noise") noise = std::stod(value());
    else if (arg == "--large") large = std::stoul(value());
    else if (arg == "--models") models = split_list(value());
    else if (arg == "--points") point_files = split_list(value());
    else if (arg == "--tools") tools = split_list(value());
    else {
      std::fprintf(stderr, "unknown argument %s\n", arg.c_str());
      return 2;
    }
  }

  std::vector<Case> cases;
  for (const auto& model : models) {
    std::string path = shared_data_file(model, "meshes");
    TriangleMesh mesh = read_triangle_mesh(path);
    double diagonal = bounding_box_diagonal(mesh.positions);
    std::string stem = std::filesystem::path(model).stem().string();
    for (std::size_t n : sizes) {
      cases.push_back({stem + " " + std::to_string(n), sample_by_area(mesh, n, 0, 7), mesh, diagonal});
      if (n >= 20000 && noise > 0)
        cases.push_back({stem + " " + std::to_string(n) + " noisy", sample_by_area(mesh, n, noise * diagonal, 7), mesh, diagonal});
    }
    if (large > 0 && model == models.front()) {
      cases.push_back({stem + " " + std::to_string(large), sample_by_area(mesh, large, 0, 7), mesh, diagonal});
      if (noise > 0)
        cases.push_back({stem + " " + std::to_string(large) + " noisy", sample_by_area(mesh, large, noise * diagonal, 7), mesh,
                         diagonal});
    }
  }
  for (const auto& file : point_files) {
    std::string path = shared_data_file(file, "points");
    PointSet points = read_points(path);
    cases.push_back({std::filesystem::path(file).filename().string(), points, std::nullopt, bounding_box_diagonal(points.positions)});
  }

  std::vector<std::vector<std::string>> table;
  for (const Case& c : cases) {
    std::fprintf(stderr, "%s ...\n", c.name.c_str());
    std::map<std::string, Row> rows;
    for (const auto& tool : tools) {
      if (tool == "a" && !c.points.has_normals()) continue;  // no true normals to give Poisson
      if (tool == "ours") rows[tool] = in_child([&] { return run_ours(c); });
      if (tool == "a") rows[tool] = in_child([&] { return run_poisson(c, Normals::True); });
      if (tool == "b") rows[tool] = in_child([&] { return run_poisson(c, Normals::JetMst); });
      if (tool == "c") rows[tool] = in_child([&] { return run_poisson(c, Normals::VcmMst); });
    }
    const Row& ours = rows["ours"];
    for (const auto& [tool, r] : rows) {
      auto ratio = [&](const char* key, bool ours_over_theirs) -> std::string {
        if (tool == "ours" || !ours.count(key) || !r.count(key) || r.at(key) <= 0 || ours.at(key) <= 0) return "-";
        return fixed(ours_over_theirs ? ours.at(key) / r.at(key) : r.at(key) / ours.at(key), 2);
      };
      std::string name = tool == "ours" ? "varimesh" : tool == "a" ? "Poisson (a) true n" : tool == "b" ? "Poisson (b) jet+MST" : "Poisson (c) VCM+MST";
      if (r.count("failed")) {
        table.push_back({c.name, name, "failed", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-"});
        continue;
      }
      std::string topology = (r.count("closed") && r.at("closed") ? "closed g" : "open g") +
                             std::to_string(r.count("genus") ? long(r.at("genus")) : -1) + " c" +
                             std::to_string(r.count("components") ? long(r.at("components")) : 0);
      if (r.count("marching_fallback") && r.at("marching_fallback")) topology += " MT";
      if (r.count("denoised") && r.at("denoised")) topology += " D";
      table.push_back({c.name, name, fixed(r.at("seconds"), 2), ratio("seconds", false), fixed(r.at("peak_mib"), 0),
                       scientific(r, "chamfer"), ratio("chamfer", true), scientific(r, "hausdorff"), ratio("hausdorff", true),
                       percent(r, "normal_consistency"), percent(r, "wrong_orientation"),
                       r.count("normal_angle") ? fixed(r.at("normal_angle"), 1) : "-", fixed(r.at("vertices"), 0), topology});
    }
  }
  std::printf("Chamfer and Hausdorff relative to the bbox diagonal, to the sampled surface (to the input points for real sets).\n"
              "normal ok: area fraction of output within 30 degrees of the true normal. wrong: oriented input normals pointing inwards.\n"
              "normal err: mean angle in degrees between the input points' oriented normal lines and the true ones (sign aside).\n"
              "V: output vertices. surface: closed/open, genus, components; MT: marching-tetrahedra fallback; D: denoised (denoise: auto).\n"
              "ratios: tool s / ours s (above 1: ours faster); ours Chamfer / tool Chamfer (below 1: ours more accurate).\n\n");
  print_table({"case", "tool", "s", "s/ours", "MiB", "Chamfer", "ours/tool", "Hausdorff", "ours/tool", "normal ok %", "wrong %", "normal err °", "V", "surface"},
              table);
  return 0;
}
