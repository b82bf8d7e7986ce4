#include "approximate/approximate.h"

#include <algorithm>
#include <cmath>

#include "approximate/fitting.h"
#include "common/error.h"
#include "mesh/convert.h"
#include "mesh/validate.h"
#include "mesh/vector_math.h"

namespace varimesh::approximate {
namespace {

void require_manifold_input(const TriangleMesh& mesh) {
  ValidationReport report = validate(to_polygon_mesh(mesh), 1);
  require_manifold(report);
  require_no_degenerate_faces(report);
  // L2,1 compares normals, and the meshing walks region boundaries in the
  // faces' order: a flipped face is an error of the input.
  require_oriented(report);
}

// k must fit the face count and give every component a proxy.
void check_proxy_count(const TriangleMesh& mesh, std::size_t components, const PartitionOptions& options) {
  const auto& k = options.proxies;
  if (!k) return;
  if (*k > mesh.triangles.size())
    throw InputError("invalid_parameter",
                     "k = " + std::to_string(*k) + " is larger than the " + std::to_string(mesh.triangles.size()) +
                         " faces of the mesh",
                     at_field("params.k"));
  if (*k < components)
    throw InputError("invalid_parameter",
                     "k = " + std::to_string(*k) + " is below the " + std::to_string(components) +
                         " connected components of the mesh (each needs a proxy)",
                     at_field("params.k"));
}

void check_mesh(const TriangleMesh& mesh) {
  if (mesh.triangles.empty()) throw InputError("empty", "the mesh has no faces", at_field("input"));
  require_manifold_input(mesh);
}

// A linear scan that accepts only meshes the full validation accepts (its
// area threshold uses the bounding box of all vertices, which is no smaller
// than that of the used ones). The full validation, with its precise error
// for the first bad element, runs only when this scan finds something.
bool passes_quick_checks(const TriangleMesh& mesh, const TriangleAdjacency& adjacency) {
  if (adjacency.non_manifold_edges > 0) return false;
  // Consistent orientation: each shared edge runs the other way in the neighbour.
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (int i = 0; i < 3; ++i) {
      const Index g = adjacency.neighbor[f][i];
      if (g < 0) continue;
      const Index a = mesh.triangles[f][i], b = mesh.triangles[f][(i + 1) % 3];
      const auto& u = mesh.triangles[g];
      if (!((u[0] == b && u[1] == a) || (u[1] == b && u[2] == a) || (u[2] == b && u[0] == a))) return false;
    }
  const double min_twice_area = 2e-14 * std::pow(bounding_box_diagonal(mesh.positions), 2);
  for (const auto& t : mesh.triangles) {
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) return false;
    const auto& p = mesh.positions;
    if (!(norm(cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]]))) >= min_twice_area)) return false;
  }
  // Every vertex's faces form one fan: a walk across the edges at the vertex
  // reaches them all.
  std::vector<Index> stack;
  std::vector<Index> reached_from(mesh.triangles.size(), -1);  // the vertex whose fan last reached each face
  for (std::size_t v = 0; v + 1 < adjacency.vertex_start.size(); ++v) {
    Index first = adjacency.vertex_start[v], last = adjacency.vertex_start[v + 1];
    if (first == last) continue;
    Index reached = 1;
    reached_from[adjacency.vertex_faces[first]] = Index(v);
    stack.assign(1, adjacency.vertex_faces[first]);
    while (!stack.empty()) {
      Index f = stack.back();
      stack.pop_back();
      for (int i = 0; i < 3; ++i) {
        const auto& t = mesh.triangles[f];
        if (t[i] != Index(v) && t[(i + 1) % 3] != Index(v)) continue;  // the edge opposite v
        Index g = adjacency.neighbor[f][i];
        if (g >= 0 && reached_from[g] != Index(v)) {
          reached_from[g] = Index(v);
          ++reached;
          stack.push_back(g);
        }
      }
    }
    if (reached != last - first) return false;
  }
  return true;
}

bool indices_in_range(const TriangleMesh& mesh) {
  for (const auto& t : mesh.triangles)
    for (Index v : t)
      if (v < 0 || std::size_t(v) >= mesh.positions.size()) return false;
  return true;
}

// The adjacency of a mesh that passed the checks (else InputError naming the
// first bad element).
TriangleAdjacency checked_adjacency(const TriangleMesh& mesh) {
  require_coordinates_in_range(mesh.positions);
  if (mesh.triangles.empty() || !indices_in_range(mesh)) check_mesh(mesh);  // throws
  TriangleAdjacency adjacency = build_adjacency(mesh);
  if (!passes_quick_checks(mesh, adjacency)) check_mesh(mesh);  // throws for the first bad element
  return adjacency;
}

bool is_closed(const TriangleAdjacency& adjacency) {
  for (const auto& around : adjacency.neighbor)
    for (Index g : around)
      if (g < 0) return false;
  return true;
}

constexpr int kClosingRetries = 4;
constexpr double kRetryTolerance = 1e-3;  // of the diagonal

// A closed component covered by one region has no region boundary, so no
// anchors: its output would be empty. Refused, naming the parameter to change.
// The partition gives each closed component two regions whenever k is at
// least the components plus the closed ones (keep_two_regions in
// partition.cpp), and always under a tolerance, so this happens only below
// that k.
void require_two_regions_per_closed_component(const TriangleAdjacency& adjacency, const std::vector<Index>& component,
                                              std::size_t components, const Partition& partition,
                                              const PartitionOptions& options) {
  std::vector<char> open(components, 0);
  std::vector<Index> region(components, -1);
  std::vector<char> several(components, 0);
  for (std::size_t f = 0; f < component.size(); ++f) {
    const Index c = component[f];
    for (Index g : adjacency.neighbor[f]) open[c] |= g < 0;
    const Index r = partition.face_label[f];
    if (region[c] < 0) region[c] = r;
    else several[c] |= region[c] != r;
  }
  const auto closed = std::size_t(std::count(open.begin(), open.end(), 0));
  for (std::size_t c = 0; c < components; ++c)
    if (!open[c] && !several[c])
      throw InputError("too_few_proxies",
                       "connected component " + std::to_string(c) +
                           " is closed and got a single proxy, which leaves no region boundary to mesh; " +
                           (options.proxies ? "give k >= " + std::to_string(components + closed) +
                                                  " (two for each closed component and one for each open one)"
                                            // not expected: under a tolerance every closed component gets two
                                            : std::string("give a smaller tolerance")),
                       at_field(options.proxies ? "params.k" : "params.tolerance"));
}

}  // namespace

std::size_t check_input(const TriangleMesh& mesh, const PartitionOptions& options) {
  std::vector<Index> component;
  std::size_t components = face_components(checked_adjacency(mesh), component);
  check_proxy_count(mesh, components, options);
  return components;
}

Approximation approximate(const TriangleMesh& mesh, const ApproximateOptions& options, Progress& progress) {
  progress.report("validate", 0.0);
  TriangleAdjacency adjacency = checked_adjacency(mesh);
  std::vector<Index> component;
  Approximation result;
  result.components = face_components(adjacency, component);
  check_proxy_count(mesh, result.components, options.partition);
  FaceGeometry faces = face_geometry(mesh);
  double diagonal = bounding_box_diagonal(mesh.positions);

  ProgressRange partition_progress(progress, 0.05, options.build_mesh ? 0.8 : 1.0);
  result.partition = partition_mesh(faces, adjacency, component, result.components, diagonal, options.partition,
                                    partition_progress);
  if (options.build_mesh) {
    require_two_regions_per_closed_component(adjacency, component, result.components, result.partition, options.partition);
    const double meshing_end = options.meshing.fit_vertices ? 0.95 : 1.0;
    ProgressRange meshing_progress(progress, 0.8, meshing_end);
    result.meshing = mesh_proxies(mesh, adjacency, faces, result.partition, options.meshing, meshing_progress);
    // A coarse chord tolerance (a good part of the diagonal) can leave two
    // regions on the same few anchors (a pillow, which the meshing drops) and
    // a hole in the output. Tighter tolerances add anchors until it closes;
    // below kRetryTolerance the output is fine-grained and the cause is the
    // regions' topology, which anchors cannot mend.
    bool closed = !is_closed(adjacency) || is_closed_manifold(result.meshing->mesh);
    for (int retry = 0; retry < kClosingRetries && !closed &&
                        result.meshing->tolerance > kRetryTolerance;
         ++retry) {
      MeshingOptions tighter = options.meshing;
      tighter.chord_tolerance = result.meshing->tolerance / 16;
      ProgressRange retry_progress(progress, meshing_end, meshing_end);  // the meshing's range is spent: no going back
      result.meshing = mesh_proxies(mesh, adjacency, faces, result.partition, tighter, retry_progress);
      closed = is_closed_manifold(result.meshing->mesh);
    }
    // Still open, or a vertex joins two fans: too few regions for the shape
    // (two on a torus: one wraps around a handle), which anchors cannot mend.
    // Refused rather than returned broken: the output is closed and manifold
    // whenever the input is.
    if (!closed)
      throw InputError("too_few_proxies",
                       "the " + std::to_string(result.partition.proxies.size()) +
                           " regions do not mesh into a closed manifold surface (a region wraps around a handle "
                           "or meets itself): give " + (options.partition.proxies ? "a larger k" : "a smaller tolerance"),
                       at_field(options.partition.proxies ? "params.k" : "params.tolerance"));
    if (options.meshing.fit_vertices) {
      ProgressRange fitting_progress(progress, meshing_end, 1.0);
      result.meshing->fitting = fit_vertices(result.meshing->mesh, mesh, adjacency, fitting_progress);
    }
  }
  for (auto& p : result.partition.proxies)
    for (int k = 0; k < 3; ++k) p.point[k] += faces.origin[k];
  return result;
}

double partition_energy(const TriangleMesh& mesh, const std::vector<Index>& face_label, Metric metric) {
  FaceGeometry faces = face_geometry(mesh);
  Index regions = 0;
  for (Index l : face_label) regions = std::max(regions, l + 1);
  std::vector<ProxyMoments> moments(static_cast<std::size_t>(regions));
  for (std::size_t f = 0; f < face_label.size(); ++f) moments[face_label[f]].add(faces, Index(f));
  double energy = 0;
  std::vector<Proxy> proxies(moments.size());
  for (std::size_t r = 0; r < moments.size(); ++r) proxies[r] = fit_proxy(moments[r], metric);
  for (std::size_t f = 0; f < face_label.size(); ++f)
    energy += face_error(faces, Index(f), proxies[face_label[f]], metric);
  return energy;
}

}  // namespace varimesh::approximate
