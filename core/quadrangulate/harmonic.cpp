#include "quadrangulate/harmonic.h"

#include <Eigen/Sparse>
#include <Eigen/CholmodSupport>
#include <Eigen/SparseCholesky>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "mesh/vector_math.h"
#include "quadrangulate/weights.h"

namespace varimesh::quadrangulate {
namespace {

using Matrix2 = Eigen::Matrix2d;

Matrix2 rotation_matrix(int quarter_turns) {
  UV x = rotate({1, 0}, quarter_turns), y = rotate({0, 1}, quarter_turns);
  Matrix2 r;
  r << x[0], y[0], x[1], y[1];
  return r;
}

// A wedge's (u, v): fixed, or rotation * (its vertex's unknown) + offset.
struct WedgeValue {
  Index unknown = -1;  // vertex unknown, -1 when fixed
  int rotation = 0;
  UV offset{0, 0};     // the fixed value, or the translation
};


// Solves the symmetric system for every column of `rhs`: supernodal Cholesky
// (CHOLMOD) takes 1M triangles in seconds where a simplicial factorisation
// takes a minute; obtuse triangles can make the matrix indefinite, and
// LDL^T takes over then.
Eigen::MatrixXd solve_symmetric(Index size, const std::vector<Eigen::Triplet<double>>& entries, const Eigen::MatrixXd& rhs) {
  Eigen::SparseMatrix<double> system(size, size);
  system.setFromTriplets(entries.begin(), entries.end());
  Eigen::MatrixXd x;
  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> cholesky(system);
  if (cholesky.info() == Eigen::Success) x = cholesky.solve(rhs);
  if (cholesky.info() == Eigen::Success && x.allFinite()) return x;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(system);
  if (ldlt.info() != Eigen::Success) throw std::runtime_error("the harmonic system could not be factorised");
  x = ldlt.solve(rhs);
  if (ldlt.info() != Eigen::Success || !x.allFinite()) throw std::runtime_error("the harmonic system could not be solved");
  return x;
}

}  // namespace

Potentials solve_potentials(const TriangleMesh& mesh, const MetaGraph& g, const MetaParameters& meta) {
  const std::size_t wedges = g.wedge_vertex.size();
  std::vector<bool> is_meta_vertex(mesh.positions.size(), false);
  for (Index v : g.meta_vertex) is_meta_vertex[v] = true;
  // Position of each path vertex along its meta-edge.
  std::vector<std::pair<Index, Index>> on_path(mesh.positions.size(), {-1, -1});
  for (std::size_t e = 0; e < g.edge_path.size(); ++e)
    for (std::size_t k = 1; k + 1 < g.edge_path[e].size(); ++k) on_path[g.edge_path[e][k]] = {Index(e), Index(k)};
  std::vector<Index> next_half(g.half_edges.size(), -1);
  for (const auto& cycle : g.face_cycle)
    for (std::size_t i = 0; i < cycle.size(); ++i) next_half[cycle[i]] = cycle[(i + 1) % cycle.size()];

  std::vector<int> pole_free_axis(mesh.positions.size(), -1);
  for (const auto& h : g.half_edges)
    if (h.pole_side && h.face >= 0) pole_free_axis[g.edge_path[h.edge][0]] = h.tag & 1;

  std::vector<Index> vertex_unknown(mesh.positions.size(), -1);
  Index unknowns = 0;
  auto unknown_of = [&](Index v) {
    if (vertex_unknown[v] < 0) vertex_unknown[v] = unknowns++;
    return vertex_unknown[v];
  };
  std::vector<WedgeValue> value(wedges);
  for (std::size_t w = 0; w < wedges; ++w) {
    Index v = g.wedge_vertex[w], h = g.wedge_half_edge[w];
    if (is_meta_vertex[v]) {
      value[w].offset = meta.corner[h];
    } else if (h < 0) {
      value[w].unknown = unknown_of(v);
    } else if (g.half_edges[h].twin < 0) {
      // On the mesh boundary: linear in arc length between the two corners.
      const auto& path = g.edge_path[g.half_edges[h].edge];
      std::vector<double> arc(path.size(), 0.0);
      for (std::size_t k = 1; k < path.size(); ++k) arc[k] = arc[k - 1] + norm(sub(mesh.positions[path[k]], mesh.positions[path[k - 1]]));
      double s = arc[on_path[v].second] / arc.back();
      if (!g.half_edges[h].forward) s = 1 - s;
      const UV& a = meta.corner[h];
      const UV& b = meta.corner[next_half[h]];
      value[w].offset = {snap(a[0] + s * (b[0] - a[0])), snap(a[1] + s * (b[1] - a[1]))};
    } else {
      value[w].unknown = unknown_of(v);
      if (!g.half_edges[h].forward) {
        value[w].rotation = meta.rotation[g.half_edges[h].edge];
        value[w].offset = meta.translation[g.half_edges[h].edge];
      }
    }
  }

  // Dirichlet energy sum over triangle edges c |X_i - X_j|^2, X = A x + d.
  std::vector<Eigen::Triplet<double>> entries;
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(2 * unknowns);
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const std::array<double, 3> weight = half_cotangents(mesh, mesh.triangles[t]);
    for (int k = 0; k < 3; ++k) {
      const double c = weight[k];
      const WedgeValue& wi = value[g.corner_wedge[t][(k + 1) % 3]];
      const WedgeValue& wj = value[g.corner_wedge[t][(k + 2) % 3]];
      Eigen::Vector2d d(wi.offset[0] - wj.offset[0], wi.offset[1] - wj.offset[1]);
      // At a pole only the coordinate across its side counts.
      Matrix2 keep = Matrix2::Identity();
      for (Index v : {mesh.triangles[t][(k + 1) % 3], mesh.triangles[t][(k + 2) % 3]})
        if (pole_free_axis[v] >= 0) keep(pole_free_axis[v], pole_free_axis[v]) = 0;
      const Matrix2 ai = keep * rotation_matrix(wi.rotation), aj = keep * rotation_matrix(wj.rotation);
      d = keep * d;
      auto add_block = [&](Index row, Index col, const Matrix2& block) {
        for (int r = 0; r < 2; ++r)
          for (int s = 0; s < 2; ++s)
            if (block(r, s) != 0) entries.emplace_back(2 * row + r, 2 * col + s, block(r, s));
      };
      if (wi.unknown >= 0) {
        add_block(wi.unknown, wi.unknown, c * ai.transpose() * ai);
        rhs.segment<2>(2 * wi.unknown) -= c * ai.transpose() * d;
      }
      if (wj.unknown >= 0) {
        add_block(wj.unknown, wj.unknown, c * aj.transpose() * aj);
        rhs.segment<2>(2 * wj.unknown) += c * aj.transpose() * d;
      }
      if (wi.unknown >= 0 && wj.unknown >= 0) {
        add_block(wi.unknown, wj.unknown, -c * ai.transpose() * aj);
        add_block(wj.unknown, wi.unknown, -c * aj.transpose() * ai);
      }
    }
  }
  Eigen::VectorXd x = Eigen::VectorXd::Zero(2 * unknowns);
  if (unknowns > 0) {
    // With poles a coordinate may have no fixed value anywhere (only jumps):
    // a tiny pull towards 0 picks one solution among those a constant apart.
    if (std::find(pole_free_axis.begin(), pole_free_axis.end(), 0) != pole_free_axis.end() ||
        std::find(pole_free_axis.begin(), pole_free_axis.end(), 1) != pole_free_axis.end()) {
      double largest = 0;
      for (const auto& entry : entries) largest = std::max(largest, std::abs(entry.value()));
      for (Index i = 0; i < 2 * unknowns; ++i) entries.emplace_back(i, i, 1e-9 * largest);
    }
    // Without switch lines and poles, u and v do not couple and their
    // matrices are the same: one factorisation of half the size serves both.
    bool separable = std::none_of(pole_free_axis.begin(), pole_free_axis.end(), [](int a) { return a >= 0; });
    for (const WedgeValue& w : value) separable = separable && w.rotation % 2 == 0;
    if (separable) {
      std::vector<Eigen::Triplet<double>> scalar;
      for (const auto& entry : entries)
        if (entry.row() % 2 == 0 && entry.col() % 2 == 0) scalar.emplace_back(entry.row() / 2, entry.col() / 2, entry.value());
      Eigen::MatrixXd sides(unknowns, 2);
      for (Index i = 0; i < unknowns; ++i) sides(i, 0) = rhs(2 * i), sides(i, 1) = rhs(2 * i + 1);
      Eigen::MatrixXd solved = solve_symmetric(unknowns, scalar, sides);
      for (Index i = 0; i < unknowns; ++i) x(2 * i) = solved(i, 0), x(2 * i + 1) = solved(i, 1);
    } else {
      x = solve_symmetric(2 * unknowns, entries, rhs);
    }
  }
  for (Eigen::Index i = 0; i < x.size(); ++i) x(i) = snap(x(i));

  Potentials result;
  result.pole_free_axis = std::move(pole_free_axis);
  result.unknowns = std::size_t(2 * unknowns);
  result.corner_uv.resize(mesh.triangles.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const WedgeValue& w = value[g.corner_wedge[t][k]];
      UV uv = w.offset;
      if (w.unknown >= 0) {
        UV r = rotate({x(2 * w.unknown), x(2 * w.unknown + 1)}, w.rotation);
        uv = {r[0] + w.offset[0], r[1] + w.offset[1]};
      }
      result.corner_uv[t][k] = uv;
    }
    for (int k = 0; k < 3; ++k)
      if (int free = result.pole_free_axis[mesh.triangles[t][k]]; free >= 0)
        result.corner_uv[t][k][free] = 0.5 * (result.corner_uv[t][(k + 1) % 3][free] + result.corner_uv[t][(k + 2) % 3][free]);
    const auto& q = result.corner_uv[t];
    double area = (q[1][0] - q[0][0]) * (q[2][1] - q[0][1]) - (q[2][0] - q[0][0]) * (q[1][1] - q[0][1]);
    if (!(area > 0)) ++result.flipped_triangles;
  }
  return result;
}

}  // namespace varimesh::quadrangulate
