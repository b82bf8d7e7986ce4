#include "quadrangulate/cross_field.h"

#include <Eigen/CholmodSupport>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>

#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <stdexcept>

#include "mesh/edge_chains.h"
#include "mesh/vector_math.h"
#include "quadrangulate/weights.h"

namespace varimesh::quadrangulate {
namespace {

using Complex = std::complex<double>;

Complex fourfold(double angle) { return std::polar(1.0, 4 * angle); }

// Per face edge (3 t + i): sharper than `feature` radians and on a chain of
// such edges at least `min_length` long.
std::vector<char> sharp_edges(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                              const std::vector<std::array<double, 3>>& dihedral, double feature, double min_length) {
  const std::size_t n = mesh.triangles.size();
  std::vector<char> sharp(3 * n, 0);
  std::vector<std::size_t> edges;  // 3 t + i, once per edge
  std::vector<std::array<Index, 2>> ends;
  for (std::size_t t = 0; t < n; ++t)
    for (int i = 0; i < 3; ++i) {
      Index u = adjacency.neighbor[t][i];
      if (u < Index(t) || !(std::abs(dihedral[t][i]) > feature)) continue;
      edges.push_back(3 * t + i);
      ends.push_back({mesh.triangles[t][i], mesh.triangles[t][(i + 1) % 3]});
    }
  const EdgeChains chains = edge_chains(ends, mesh.positions.size());
  std::vector<double> chain_length(edges.size(), 0.0);
  for (std::size_t e = 0; e < edges.size(); ++e)
    chain_length[chains.chain[e]] += norm(sub(mesh.positions[ends[e][1]], mesh.positions[ends[e][0]]));
  for (std::size_t e = 0; e < edges.size(); ++e) {
    if (chain_length[chains.chain[e]] < min_length) continue;
    const std::size_t t = edges[e] / 3;
    const int i = int(edges[e] % 3);
    const Index u = adjacency.neighbor[t][i];
    int j = 0;
    while (adjacency.neighbor[u][j] != Index(t)) ++j;
    sharp[edges[e]] = sharp[3 * std::size_t(u) + std::size_t(j)] = 1;
  }
  return sharp;
}

}  // namespace

FaceFrames face_frames(const TriangleMesh& mesh) {
  const std::size_t n = mesh.triangles.size();
  FaceFrames frames;
  frames.normal.resize(n);
  frames.first.resize(n);
  frames.second.resize(n);
  frames.edge_angle.resize(n);
  for (std::size_t t = 0; t < n; ++t) {
    const auto& tri = mesh.triangles[t];
    const Point3 &a = mesh.positions[tri[0]], &b = mesh.positions[tri[1]], &c = mesh.positions[tri[2]];
    frames.normal[t] = normalized(cross(sub(b, a), sub(c, a)), {0, 0, 1});
    frames.first[t] = normalized(sub(b, a), {1, 0, 0});
    frames.second[t] = cross(frames.normal[t], frames.first[t]);
    for (int i = 0; i < 3; ++i) {
      Vector3 e = sub(mesh.positions[tri[(i + 1) % 3]], mesh.positions[tri[i]]);
      frames.edge_angle[t][i] = std::atan2(dot(e, frames.second[t]), dot(e, frames.first[t]));
    }
  }
  return frames;
}

std::vector<std::array<double, 3>> dihedral_angles(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                                                   const FaceFrames& frames) {
  std::vector<std::array<double, 3>> angle(mesh.triangles.size(), {0, 0, 0});
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    for (int i = 0; i < 3; ++i) {
      Index u = adjacency.neighbor[t][i];
      if (u < 0) continue;
      const Vector3 &n = frames.normal[t], &m = frames.normal[u];
      Vector3 e = sub(mesh.positions[mesh.triangles[t][(i + 1) % 3]], mesh.positions[mesh.triangles[t][i]]);
      // Positive where the surface folds away from its normals (convex).
      angle[t][i] = std::atan2(dot(cross(n, m), normalized(e, {0, 0, 0})), dot(n, m));
    }
  return angle;
}

CrossField smooth_cross_field(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FaceFrames& frames,
                              const CrossFieldOptions& options) {
  const std::size_t n = mesh.triangles.size();
  const auto dihedral = dihedral_angles(mesh, adjacency, frames);
  const double feature = options.feature_angle_degrees * std::numbers::pi / 180;
  double mean_edge = 0;
  for (std::size_t t = 0; t < n; ++t)
    mean_edge += norm(sub(mesh.positions[mesh.triangles[t][1]], mesh.positions[mesh.triangles[t][0]]));
  mean_edge /= double(std::max<std::size_t>(n, 1));
  // A round of neighbour sums spreads by about an edge length in each
  // direction of a random walk: (length / edge)^2 rounds reach `length`.
  const double reach = options.smoothing_length / std::max(mean_edge, 1e-300);
  const int tensor_rounds = std::clamp(int(std::lround(reach * reach)), 1, 30);
  CrossField field;
  field.angle.assign(n, 0.0);
  field.constrained.assign(n, 0);
  field.feature.assign(n, {0, 0, 0});

  // Creases: chains of sharp edges through vertices with two of them. A
  // chain shorter than `min_crease_length` is noise (a spike, a scanning
  // artefact), not a feature to follow.
  std::vector<char> sharp = sharp_edges(mesh, adjacency, dihedral, feature, options.min_crease_length);
  // Hard alignment: faces with a crease or boundary edge take the direction
  // of the longest one.
  std::vector<Complex> known(n, 0.0), target(n, 0.0);
  std::vector<double> area(n), weight(n, 0.0);
  double total_area = 0;
  for (std::size_t t = 0; t < n; ++t) {
    const auto& tri = mesh.triangles[t];
    double longest = 0;
    for (int i = 0; i < 3; ++i) {
      const double length = norm(sub(mesh.positions[tri[(i + 1) % 3]], mesh.positions[tri[i]]));
      if (adjacency.neighbor[t][i] >= 0 && !sharp[3 * t + i]) continue;
      field.feature[t][i] = 1;
      if (adjacency.neighbor[t][i] >= 0 && Index(t) < adjacency.neighbor[t][i]) ++field.feature_edges;
      if (length > longest) {
        longest = length;
        field.constrained[t] = 1;
        known[t] = fourfold(frames.edge_angle[t][i]);
      }
    }
    area[t] = triangle_area(mesh, tri);
    total_area += area[t];
  }
  // Soft alignment with the principal directions of the edge-based curvature
  // tensor, sum of dihedral * length * e e^T (Cohen-Steiner and Morvan,
  // "Restricted Delaunay triangulations and normal cycle", 2003), averaged
  // over about a quad's width so that noise below the quad size does not
  // steer the field. Its weight grows with the anisotropy at that scale.
  {
    using Tensor = std::array<double, 6>;  // xx, xy, xz, yy, yz, zz
    std::vector<Tensor> tensor(n, Tensor{});
    std::vector<double> measure(area);
    for (std::size_t t = 0; t < n; ++t)
      for (int i = 0; i < 3; ++i) {
        if (field.feature[t][i]) continue;
        const auto& tri = mesh.triangles[t];
        Vector3 e = sub(mesh.positions[tri[(i + 1) % 3]], mesh.positions[tri[i]]);
        double length = norm(e);
        if (!(length > 0)) continue;
        // Half of the edge's share goes to each of its two faces.
        const double c = 0.5 * dihedral[t][i] / length;
        Tensor& m = tensor[t];
        m[0] += c * e[0] * e[0], m[1] += c * e[0] * e[1], m[2] += c * e[0] * e[2];
        m[3] += c * e[1] * e[1], m[4] += c * e[1] * e[2], m[5] += c * e[2] * e[2];
      }
    for (int round = 0; round < tensor_rounds; ++round) {
      std::vector<Tensor> next(tensor);
      std::vector<double> next_measure(measure);
      for (std::size_t t = 0; t < n; ++t)
        for (int i = 0; i < 3; ++i) {
          Index u = adjacency.neighbor[t][i];
          if (u < 0) continue;
          for (int k = 0; k < 6; ++k) next[t][k] += tensor[u][k];
          next_measure[t] += measure[u];
        }
      tensor.swap(next);
      measure.swap(next_measure);
    }
    for (std::size_t t = 0; t < n; ++t) {
      const Tensor& m = tensor[t];
      auto apply = [&](const Vector3& x) {
        return Vector3{m[0] * x[0] + m[1] * x[1] + m[2] * x[2], m[1] * x[0] + m[3] * x[1] + m[4] * x[2],
                       m[2] * x[0] + m[4] * x[1] + m[5] * x[2]};
      };
      const Vector3 &e1 = frames.first[t], &e2 = frames.second[t];
      const double a = dot(e1, apply(e1)) / measure[t], b = dot(e1, apply(e2)) / measure[t], d = dot(e2, apply(e2)) / measure[t];
      // Eigen-directions of [a b; b d]: at angle phi with tan(2 phi) = 2b / (a - d).
      const double anisotropy = std::hypot(a - d, 2 * b);  // |k1 - k2|
      if (!(anisotropy > 0)) continue;
      target[t] = Complex(a - d, 2 * b) / anisotropy;  // exp(2 i phi)
      target[t] *= target[t];                          // exp(4 i phi)
      weight[t] = options.curvature_weight * std::min(1.0, anisotropy * options.smoothing_length);
    }
  }
  // A component with no crease needs one fixed face to leave the trivial
  // zero field: its most anisotropic one.
  std::vector<Index> component;
  std::size_t components = face_components(adjacency, component);
  std::vector<Index> strongest(components, -1);
  std::vector<char> has_constraint(components, 0);
  for (std::size_t t = 0; t < n; ++t) {
    Index c = component[t];
    if (field.constrained[t]) has_constraint[c] = 1;
    if (strongest[c] < 0 || weight[t] > weight[strongest[c]]) strongest[c] = Index(t);
  }
  for (std::size_t c = 0; c < components; ++c)
    if (!has_constraint[c]) {
      Index t = strongest[c];
      field.constrained[t] = 1;
      known[t] = std::abs(target[t]) > 0 ? target[t] / std::abs(target[t]) : Complex(1, 0);
    }

  std::vector<Index> unknown(n, -1);
  Index unknowns = 0;
  for (std::size_t t = 0; t < n; ++t)
    if (!field.constrained[t]) unknown[t] = unknowns++;
  // The smoothness energy sum |rho z_t - z_u|^2 plus the pull
  // sum w |z_t - target_t|^2, as the Hermitian system A z = b over the free
  // faces (half the size, and less fill, than its real 2 x 2 block form).
  std::vector<Eigen::Triplet<Complex>> entries;
  Eigen::VectorXcd rhs = Eigen::VectorXcd::Zero(unknowns);
  const double mean_area = total_area / double(n);
  for (std::size_t t = 0; t < n; ++t) {
    if (unknown[t] >= 0) {
      double w = weight[t] * area[t] / mean_area;
      entries.emplace_back(unknown[t], unknown[t], Complex(w + 1e-9, 0));
      rhs(unknown[t]) += w * target[t];
    }
    for (int i = 0; i < 3; ++i) {
      Index u = adjacency.neighbor[t][i];
      if (u < 0 || u < Index(t)) continue;
      int j = 0;
      while (adjacency.neighbor[u][j] != Index(t)) ++j;
      // The edge has angle a in t and (reversed, which a cross ignores) b in
      // u: transport from t to u multiplies z by exp(4 i (b - a)).
      // (Uniform weights: cotangent-like ones gave the same singularities.)
      const Complex rho = fourfold(frames.edge_angle[u][j] - frames.edge_angle[t][i]);
      const Index a = unknown[t], b = unknown[u];
      if (a >= 0) entries.emplace_back(a, a, Complex(1, 0));
      if (b >= 0) entries.emplace_back(b, b, Complex(1, 0));
      if (a >= 0 && b >= 0) {
        entries.emplace_back(a, b, -std::conj(rho));
        entries.emplace_back(b, a, -rho);
      } else if (a >= 0) {
        rhs(a) += std::conj(rho) * known[u];
      } else if (b >= 0) {
        rhs(b) += rho * known[t];
      }
    }
  }
  Eigen::VectorXcd z = Eigen::VectorXcd::Zero(unknowns);
  if (unknowns > 0) {
    Eigen::SparseMatrix<Complex> system(unknowns, unknowns);
    system.setFromTriplets(entries.begin(), entries.end());
    Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<Complex>> cholesky(system);
    if (cholesky.info() != Eigen::Success) throw std::runtime_error("the cross field system could not be factorised");
    z = cholesky.solve(rhs);
    if (!z.allFinite()) throw std::runtime_error("the cross field system could not be solved");
  }
  for (std::size_t t = 0; t < n; ++t) {
    Complex value = unknown[t] >= 0 ? z(unknown[t]) : known[t];
    field.angle[t] = std::arg(value) / 4;
  }
  return field;
}

}  // namespace varimesh::quadrangulate
