#include "approximate/approximate.h"

#include <cmath>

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
}

}  // namespace

namespace {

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

}  // namespace

std::size_t check_input(const TriangleMesh& mesh, const PartitionOptions& options) {
  check_mesh(mesh);
  std::vector<Index> component;
  std::size_t components = face_components(build_adjacency(mesh), component);
  check_proxy_count(mesh, components, options);
  return components;
}

Approximation approximate(const TriangleMesh& mesh, const ApproximateOptions& options, Progress& progress) {
  progress.report("validate", 0.0);
  check_mesh(mesh);
  TriangleAdjacency adjacency = build_adjacency(mesh);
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
    ProgressRange meshing_progress(progress, 0.8, 1.0);
    result.meshing = mesh_proxies(mesh, adjacency, faces, result.partition, options.meshing, meshing_progress);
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
