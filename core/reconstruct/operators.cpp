#include "reconstruct/operators.h"

#include <algorithm>

#include "mesh/vector_math.h"

namespace varimesh::reconstruct {
namespace {

using Sparse = Eigen::SparseMatrix<double>;

Sparse laplacian(std::size_t n, const std::vector<std::array<Index, 2>>& edges, const std::vector<double>& weight) {
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(4 * edges.size());
  for (std::size_t e = 0; e < edges.size(); ++e) {
    auto [a, b] = edges[e];
    entries.emplace_back(a, a, weight[e]);
    entries.emplace_back(b, b, weight[e]);
    entries.emplace_back(a, b, -weight[e]);
    entries.emplace_back(b, a, -weight[e]);
  }
  Sparse m{Eigen::Index(n), Eigen::Index(n)};
  m.setFromTriplets(entries.begin(), entries.end());
  return m;
}

double mean_diagonal(const Sparse& m) {
  double sum = 0;
  for (Eigen::Index i = 0; i < m.rows(); ++i) sum += m.coeff(i, i);
  return m.rows() > 0 && sum > 0 ? sum / double(m.rows()) : 1.0;
}

// eᵀ C e / eᵀ e for the symmetric tensor C.
double along(const Tensor& c, const Vector3& e) {
  double q = c[0] * e[0] * e[0] + c[3] * e[1] * e[1] + c[5] * e[2] * e[2] +
             2 * (c[1] * e[0] * e[1] + c[2] * e[0] * e[2] + c[4] * e[1] * e[2]);
  return q / dot(e, e);
}

}  // namespace

Energies assemble_energies(const TetComplex& complex, const EdgeGraph& graph, const std::vector<Tensor>& tensors,
                           const EnergyWeights& weights, const std::vector<Barycentric>& data_points) {
  const std::size_t n = complex.vertex_count(), edge_count = graph.edges.size();
  const Tensor identity{1, 0, 0, 1, 0, 1};
  const Tensor zero{0, 0, 0, 0, 0, 0};
  // The bounding-sphere points only bound the Voronoi cells: no reward for a
  // gradient out there, or the far field would carry the eigenfunction.
  auto tensor_of = [&](Index v) -> const Tensor& {
    if (std::size_t(v) < tensors.size()) return tensors[v];
    return std::size_t(v) < complex.point_count + complex.sphere_count ? zero : identity;
  };

  // ⋆ and ⋆_C. A Delaunay dual face has a non-negative area; truncated faces
  // on the hull can come out slightly negative: clamp, so both stay semi-definite.
  std::vector<double> star(edge_count), star_c(edge_count);
  for (std::size_t e = 0; e < edge_count; ++e) {
    auto [a, b] = graph.edges[e];
    star[e] = std::max(0.0, graph.dual_area[e]) / graph.length[e];
    Tensor c;
    for (int k = 0; k < 6; ++k) c[k] = 0.5 * (tensor_of(a)[k] + tensor_of(b)[k]);
    star_c[e] = star[e] * along(c, sub(complex.positions[b], complex.positions[a]));
  }
  Energies out;
  out.anisotropic_dirichlet = laplacian(n, graph.edges, star_c);
  Sparse dirichlet = laplacian(n, graph.edges, star);
  // The reference's (d0ᵀ⋆d0)², not the mass-weighted (d0ᵀ⋆d0) M⁻¹ (d0ᵀ⋆d0):
  // measured, the latter makes variations in the huge tetrahedra far from the
  // points nearly free, and the eigenfunction then lives out there.
  Sparse biharmonic = dirichlet * dirichlet;

  std::vector<Eigen::Triplet<double>> point_terms;  // the L2 and data-fitting terms
  const double volume_scale = [&] {
    double sum = 0;
    for (double v : graph.vertex_volume) sum += v;
    return sum > 0 ? sum / double(n) : 1.0;
  }();
  for (std::size_t v = 0; v < n; ++v) {
    double d = weights.l2 * graph.vertex_volume[v] / volume_scale;
    if (v < complex.point_count && data_points.empty()) d += weights.data_fit;
    point_terms.emplace_back(Index(v), Index(v), d);
  }
  // f(p)² = (Σ w_k f_k)²: a 4x4 block per point, scaled so the term weighs
  // μ_fit per vertex, as when the points are the vertices.
  const double per_point = data_points.empty() ? 0.0 : weights.data_fit * double(complex.point_count) / double(data_points.size());
  for (const Barycentric& p : data_points)
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) point_terms.emplace_back(p.vertices[i], p.vertices[j], per_point * p.weights[i] * p.weights[j]);
  Sparse point_matrix{Eigen::Index(n), Eigen::Index(n)};
  point_matrix.setFromTriplets(point_terms.begin(), point_terms.end());
  out.constraint = biharmonic / mean_diagonal(biharmonic) + point_matrix;
  if (weights.laplacian > 0) out.constraint += dirichlet * (weights.laplacian / mean_diagonal(dirichlet));
  out.constraint.makeCompressed();
  return out;
}

}  // namespace varimesh::reconstruct
