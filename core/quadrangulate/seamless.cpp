#include "quadrangulate/seamless.h"

#include <Eigen/CholmodSupport>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>

#include <algorithm>
#include <functional>
#include <cmath>
#include <numbers>
#include <optional>
#include <queue>
#include <set>
#include <stdexcept>
#include <unordered_map>

#include "mesh/vector_math.h"
#include "quadrangulate/pinned_solver.h"
#include "quadrangulate/weights.h"

namespace varimesh::quadrangulate {
namespace {

constexpr double kQuarter = std::numbers::pi / 2;
constexpr double kCreaseMisalignment = std::numbers::pi / 180;  // 1 degree
// Weight of a crease edge's equality, relative to a typical diagonal entry
// of the energy: soft. Held stiffly (1e4), creases that cannot all be
// isolines (a loop around a flat cap, chains that meet at odd angles) fold
// faces far from any singularity: 35 flipped triangles on the Max Planck
// head against 7, 2 on fandisk against 0, and the tiling follows the creases
// as closely (bench_quadrangulate's Hausdorff within 10%).
constexpr double kCreaseWeight = 1;
// A mesh boundary is held stiffly: a soft pull leaves its vertices between
// integers and the last row of quads along it open (an open cylinder at 200
// quads: 58 broken isolines and 6.6% Hausdorff, against none and 0.33%).
constexpr double kBoundaryWeight = 1e4;

int mod4(int r) { return ((r % 4) + 4) % 4; }

int edge_towards(const TriangleAdjacency& adjacency, Index u, Index t) {
  for (int j = 0; j < 3; ++j)
    if (adjacency.neighbor[u][j] == t) return j;
  return -1;
}

// Quarter turns between t's cross transported over its edge i and the cross
// of the neighbour u (edge j there).
int period_jump(const FaceFrames& frames, const std::vector<double>& angle, Index t, int i, Index u, int j) {
  double transported = angle[t] - frames.edge_angle[t][i] + frames.edge_angle[u][j] + std::numbers::pi;
  return int(std::lround((angle[u] - transported) / kQuarter));
}

// Per face edge i of t: the matching, in quarter turns q, of t's cross with
// its neighbour u's: theta_u ~ theta_t + (transport over the edge) + q pi/2.
using Matchings = std::vector<std::array<int, 3>>;

Matchings nearest_matchings(const TriangleAdjacency& adjacency, const FaceFrames& frames, const std::vector<double>& angle) {
  Matchings q(angle.size(), {0, 0, 0});
  for (std::size_t t = 0; t < angle.size(); ++t)
    for (int i = 0; i < 3; ++i) {
      Index u = adjacency.neighbor[t][i];
      if (u < Index(t)) continue;  // each edge once; skips the boundary
      // The twin's jump by the same formula is -q - 4 (the transport's pi
      // turns the other way), except where the difference lies exactly
      // half-way between two quarter turns, as it can on a symmetric mesh:
      // rounding both sides then broke the fans' turn counts.
      const int j = edge_towards(adjacency, u, Index(t));
      q[t][i] = period_jump(frames, angle, Index(t), i, u, j);
      q[u][j] = -q[t][i] - 4;
    }
  return q;
}

// Turns every face's cross by whole quarter turns so that it matches its
// parent's over a spanning tree of the edges `may_cross` allows; updates the
// matchings and returns which edges the tree uses.
template <typename MayCross>
std::vector<std::array<char, 3>> comb(const TriangleAdjacency& adjacency, std::vector<double>& angle, Matchings& matching,
                                      MayCross&& may_cross) {
  const std::size_t n = angle.size();
  std::vector<std::array<char, 3>> in_tree(n, {0, 0, 0});
  std::vector<int> turn(n, 0);
  std::vector<char> seen(n, 0);
  std::queue<Index> queue;
  for (std::size_t root = 0; root < n; ++root) {
    if (seen[root]) continue;
    seen[root] = 1;
    queue.push(Index(root));
    while (!queue.empty()) {
      Index t = queue.front();
      queue.pop();
      for (int i = 0; i < 3; ++i) {
        Index u = adjacency.neighbor[t][i];
        if (u < 0 || seen[u] || !may_cross(t, i)) continue;
        turn[u] = turn[t] + matching[t][i];
        seen[u] = 1;
        in_tree[t][i] = in_tree[u][edge_towards(adjacency, u, t)] = 1;
        queue.push(u);
      }
    }
  }
  for (std::size_t t = 0; t < n; ++t) {
    angle[t] -= turn[t] * kQuarter;
    for (int i = 0; i < 3; ++i)
      if (Index u = adjacency.neighbor[t][i]; u >= 0) matching[t][i] += turn[t] - turn[u];
  }
  return in_tree;
}

// The faces around vertex v in order, each with v's corner, crossing from a
// face to the next over its edge (corner + 2) % 3, which ends at v. Starts at
// a boundary edge when v has one (`closed` false), else anywhere.
struct Fan {
  std::vector<std::pair<Index, int>> faces;
  bool closed = true;
};

Fan fan_around(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, Index v) {
  Fan fan;
  auto corner_of = [&](Index t) {
    int k = 0;
    while (mesh.triangles[t][k] != v) ++k;
    return k;
  };
  Index start = adjacency.vertex_faces[adjacency.vertex_start[v]];
  for (Index s = adjacency.vertex_start[v]; s < adjacency.vertex_start[v + 1]; ++s) {
    Index t = adjacency.vertex_faces[s];
    if (adjacency.neighbor[t][corner_of(t)] < 0) {
      start = t;
      fan.closed = false;
      break;
    }
  }
  const Index size = adjacency.vertex_start[v + 1] - adjacency.vertex_start[v];
  Index t = start;
  for (Index step = 0; step < size; ++step) {
    int k = corner_of(t);
    fan.faces.push_back({t, k});
    Index next = adjacency.neighbor[t][(k + 2) % 3];
    if (next < 0 || next == start) break;
    t = next;
  }
  return fan;
}

double mean_edge_length(const TriangleMesh& mesh) {
  double sum = 0;
  for (const auto& t : mesh.triangles)
    for (int i = 0; i < 3; ++i) sum += norm(sub(mesh.positions[t[(i + 1) % 3]], mesh.positions[t[i]]));
  return sum / double(3 * std::max<std::size_t>(mesh.triangles.size(), 1));
}

// Edits to the field's singularities by its matchings alone: raising the
// matching across every edge of a vertex path by one quarter turn moves a
// quarter of index from one end of the path to the other (the vertices in
// between see the change twice, in opposite directions).
class SingularityEditor {
 public:
  SingularityEditor(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FaceFrames& frames,
                    const std::vector<Fan>& fans, const std::vector<double>& angle, Matchings& matching)
      : quarters(mesh.positions.size(), 0), mesh_(mesh), adjacency_(adjacency), frames_(frames), fans_(fans),
        angle_(angle), matching_(matching), parent_(mesh.positions.size(), -1), depth_(mesh.positions.size(), -1) {
    for (std::size_t v = 0; v < quarters.size(); ++v) quarters[v] = index_of(Index(v));
  }

  // The field's index at v in quarter turns, signed: its turn relative to
  // parallel transport around v plus v's angle defect, over 2 pi / 4. Unlike
  // the matchings' sum mod 4 it tells +1/4 from -3/4 and sees index 1.
  int index_of(Index v) const {
    if (!fans_[v].closed || fans_[v].faces.empty()) return 0;
    double total = 2 * std::numbers::pi;
    for (auto [t, k] : fans_[v].faces) {
      const auto& tri = mesh_.triangles[t];
      const Vector3 a = sub(mesh_.positions[tri[(k + 1) % 3]], mesh_.positions[tri[k]]);
      const Vector3 b = sub(mesh_.positions[tri[(k + 2) % 3]], mesh_.positions[tri[k]]);
      total -= std::atan2(norm(cross(a, b)), dot(a, b));
      const int i = (k + 2) % 3;
      const Index u = adjacency_.neighbor[t][i];
      const double transported = angle_[t] - frames_.edge_angle[t][i] + frames_.edge_angle[u][edge_towards(adjacency_, u, t)] +
                                 std::numbers::pi;
      total += angle_[u] - transported - matching_[t][i] * kQuarter;
    }
    return int(std::lround(total / kQuarter));
  }

  // Close singularities of opposite sign are noise at the quad scale (they
  // would round to the same or neighbouring integer points and fold the
  // tiling): move each onto the nearest one within `rings` edges.
  std::size_t merge_close(int rings) {
    std::size_t moved = 0;
    for (std::size_t s = 0; s < quarters.size(); ++s) {
      if (quarters[s] == 0) continue;
      Index w = nearest(Index(s), rings, [&](Index x) { return quarters[x] * quarters[s] < 0; });
      if (w >= 0 && move_quarter(Index(s), w)) ++moved;
    }
    return moved;
  }

  // An index of +-1/2 or more would be a vertex of valence 2, 6, 0, 8...:
  // keep a quarter where it is and move the others about `distance` away,
  // to regular vertices spread around it.
  std::size_t split_large(double distance) {
    std::size_t moved = 0;
    for (std::size_t s = 0; s < quarters.size(); ++s) {
      std::vector<Index> placed;
      while (std::abs(quarters[s]) >= 2) {
        std::vector<Index> ring = shell_at(Index(s), distance);
        Index best = -1;
        double best_distance = -1;
        for (Index x : ring) {
          if (quarters[x] != 0) continue;
          double closest = INFINITY;
          for (Index p : placed) closest = std::min(closest, norm(sub(mesh_.positions[x], mesh_.positions[p])));
          if (closest > best_distance) best = x, best_distance = closest;
        }
        if (best < 0 || !move_quarter(Index(s), best)) break;
        placed.push_back(best);
        ++moved;
      }
    }
    return moved;
  }

  std::vector<int> quarters;

 private:
  template <typename Accept>
  Index nearest(Index s, int rings, Accept&& accept) {
    Index found = -1;
    search(s, rings, [&](Index x, int) {
      if (found < 0 && accept(x)) found = x;
      return found >= 0;
    });
    return found;
  }

  // The vertices first reached at `distance` or more from s.
  std::vector<Index> shell_at(Index s, double distance) {
    std::vector<Index> shell;
    const Point3& centre = mesh_.positions[s];
    search(s, 256, [&](Index x, int) {
      if (norm(sub(mesh_.positions[x], centre)) >= distance) shell.push_back(x);
      return false;
    }, [&](Index x) { return norm(sub(mesh_.positions[x], centre)) < distance; });
    return shell;
  }

  // Breadth-first over interior vertices from s, going on from those
  // `expand` accepts; visit(x, depth) returns true to stop. Leaves parent_
  // set for move_quarter().
  template <typename Visit, typename Expand = bool (*)(Index)>
  void search(Index s, int rings, Visit&& visit, Expand expand = [](Index) { return true; }) {
    for (Index v : touched_) depth_[v] = -1, parent_[v] = -1;
    touched_.assign(1, s);
    depth_[s] = 0;
    std::vector<Index> frontier{s};
    for (int ring = 1; ring <= rings && !frontier.empty(); ++ring) {
      std::vector<Index> next;
      for (Index v : frontier)
        for (auto [t, k] : fans_[v].faces) {
          Index x = mesh_.triangles[t][(k + 1) % 3];
          if (depth_[x] >= 0 || !fans_[x].closed) continue;
          depth_[x] = ring, parent_[x] = v;
          touched_.push_back(x);
          if (expand(x)) next.push_back(x);
          if (visit(x, ring)) return;
        }
      frontier.swap(next);
    }
  }

  // Moves a quarter of s's index to w along the search tree's path; keeps
  // the change only if it did exactly that.
  bool move_quarter(Index s, Index w) {
    std::vector<std::pair<Index, int>> path;  // half-edges a -> b from s to w
    std::vector<Index> inner;
    for (Index b = w; b != s; b = parent_[b]) {
      Index a = parent_[b];
      if (a != s) inner.push_back(a);
      for (auto [t, k] : fans_[a].faces)
        if (mesh_.triangles[t][(k + 1) % 3] == b) path.push_back({t, k});
    }
    auto shift = [&](int delta) {
      for (auto [t, i] : path) {
        Index u = adjacency_.neighbor[t][i];
        matching_[t][i] += delta;
        matching_[u][edge_towards(adjacency_, u, t)] -= delta;
      }
    };
    const int step = quarters[s] > 0 ? 1 : -1;
    for (int delta : {1, -1}) {
      shift(delta);
      bool moved = index_of(s) == quarters[s] - step && index_of(w) == quarters[w] + step;
      for (Index x : inner) moved = moved && index_of(x) == quarters[x];
      if (moved) {
        quarters[s] -= step;
        quarters[w] += step;
        return true;
      }
      shift(-delta);
    }
    return false;
  }

  const TriangleMesh& mesh_;
  const TriangleAdjacency& adjacency_;
  const FaceFrames& frames_;
  const std::vector<Fan>& fans_;
  const std::vector<double>& angle_;
  Matchings& matching_;
  std::vector<Index> parent_, touched_;
  std::vector<int> depth_;
};

// The smoothest angles for fixed matchings: least squares on the
// differences across edges, a weak pull towards the angles as they were,
// crease and boundary faces held.
void smooth_angles(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FaceFrames& frames,
                   const std::vector<char>& held, const Matchings& matching, std::vector<double>& angle, double pull) {
  const std::size_t n = mesh.triangles.size();
  std::vector<Index> unknown(n, -1);
  Index unknowns = 0;
  for (std::size_t t = 0; t < n; ++t)
    if (!held[t]) unknown[t] = unknowns++;
  if (unknowns == 0) return;
  std::vector<Eigen::Triplet<double>> entries;
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(unknowns);
  for (std::size_t t = 0; t < n; ++t) {
    if (unknown[t] >= 0) entries.emplace_back(unknown[t], unknown[t], pull), rhs(unknown[t]) += pull * angle[t];
    for (int i = 0; i < 3; ++i) {
      Index u = adjacency.neighbor[t][i];
      if (u < Index(t)) continue;  // each edge once; skips the boundary
      const int j = edge_towards(adjacency, u, Index(t));
      // (theta_u - theta_t - d)^2
      const double d = frames.edge_angle[u][j] + std::numbers::pi - frames.edge_angle[t][i] + matching[t][i] * kQuarter;
      const Index a = unknown[t], b = unknown[u];
      if (a >= 0) entries.emplace_back(a, a, 1), rhs(a) -= d;
      if (b >= 0) entries.emplace_back(b, b, 1), rhs(b) += d;
      if (a >= 0 && b >= 0) entries.emplace_back(a, b, -1), entries.emplace_back(b, a, -1);
      if (a >= 0 && b < 0) rhs(a) += angle[u];
      if (b >= 0 && a < 0) rhs(b) += angle[t];
    }
  }
  Eigen::SparseMatrix<double> system(unknowns, unknowns);
  system.setFromTriplets(entries.begin(), entries.end());
  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> cholesky(system);
  if (cholesky.info() != Eigen::Success) return;
  Eigen::VectorXd x = cholesky.solve(rhs);
  if (!x.allFinite()) return;
  for (std::size_t t = 0; t < n; ++t)
    if (unknown[t] >= 0) angle[t] = x(unknown[t]);
}

// sign * rotate(translation of chain, turns), with turns 0 or 1 (a half
// turn is a sign).
struct Term {
  Index chain;
  int turns, sign;
};

// A corner's (u, v) as rotate(x, turns) + sum of terms, x its vertex's (u, v).
struct CornerValue {
  int turns = 0;
  std::vector<Term> terms;
};

struct Crossing {
  int rotation = 0;
  Index chain = -1;  // -1: no cut
  bool from_left = true;
};

void apply(CornerValue& value, const Crossing& c) {
  if (c.rotation == 0 && c.chain < 0) return;
  auto add_term = [&](Index chain, int turns, int sign) {
    turns = mod4(turns);
    if (turns >= 2) turns -= 2, sign = -sign;
    for (auto it = value.terms.begin(); it != value.terms.end(); ++it)
      if (it->chain == chain && it->turns == turns) {
        it->sign += sign;
        if (it->sign == 0) value.terms.erase(it);
        return;
      }
    value.terms.push_back({chain, turns, sign});
  };
  const int q = c.from_left ? c.rotation : mod4(-c.rotation);
  std::vector<Term> old = std::move(value.terms);
  value.terms.clear();
  value.turns = mod4(value.turns + q);
  for (const Term& t : old) add_term(t.chain, t.turns + q, t.sign);
  if (c.chain >= 0) {
    // From the left x' = R x + tau; from the right x' = R^-1 x - R^-1 tau.
    if (c.from_left) add_term(c.chain, 0, 1);
    else add_term(c.chain, q, -1);
  }
}

// Row r of the rotation by `turns` quarter turns, as coefficients of (x, y).
std::array<double, 2> rotation_row(int turns, int r) {
  UV x = rotate({1, 0}, turns), y = rotate({0, 1}, turns);
  return {r == 0 ? x[0] : x[1], r == 0 ? y[0] : y[1]};
}

bool near_integer(double x) { return std::abs(x - std::round(x)) < 1e-6; }

// The cut graph: the edges a spanning tree of the faces does not cross, and
// the boundary, pruned of branches that end at a regular vertex. Per face
// edge: cut or not.
std::vector<std::array<char, 3>> cut_graph(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                                           const std::vector<Fan>& fans, const std::vector<std::array<char, 3>>& in_tree,
                                           const std::vector<int>& loop_turns) {
  const std::size_t faces = mesh.triangles.size(), vertices = mesh.positions.size();
  std::vector<std::array<char, 3>> cut(faces, {0, 0, 0});
  std::vector<int> cut_degree(vertices, 0);
  for (std::size_t t = 0; t < faces; ++t)
    for (int i = 0; i < 3; ++i) {
      Index u = adjacency.neighbor[t][i];
      if (in_tree[t][i] || (u >= 0 && u < Index(t))) continue;
      cut[t][i] = 1;
      if (u >= 0) cut[u][edge_towards(adjacency, u, Index(t))] = 1;
      ++cut_degree[mesh.triangles[t][i]];
      ++cut_degree[mesh.triangles[t][(i + 1) % 3]];
    }
  {
    std::vector<Index> dangling;
    for (std::size_t v = 0; v < vertices; ++v)
      if (cut_degree[v] == 1 && loop_turns[v] == 0) dangling.push_back(Index(v));
    while (!dangling.empty()) {
      Index v = dangling.back();
      dangling.pop_back();
      if (cut_degree[v] != 1) continue;
      for (auto [t, k] : fans[v].faces)
        for (int i : {k, (k + 2) % 3}) {
          if (!cut[t][i] || adjacency.neighbor[t][i] < 0) continue;
          Index u = adjacency.neighbor[t][i];
          cut[t][i] = cut[u][edge_towards(adjacency, u, t)] = 0;
          Index other = mesh.triangles[t][i] == v ? mesh.triangles[t][(i + 1) % 3] : mesh.triangles[t][i];
          --cut_degree[v];
          if (--cut_degree[other] == 1 && loop_turns[other] == 0) dangling.push_back(other);
          goto next_vertex;
        }
    next_vertex:;
    }
  }
  return cut;
}

// Cut chains: runs of cut edges between nodes (singular vertices, branch
// points, boundary vertices). Each chain shares one rotation and one
// translation between its left faces' charts and its right faces'.
struct CutChains {
  std::vector<std::array<Index, 3>> chain_of;  // per face edge, -1 off the cut
  std::vector<char> left_side;                 // per face edge (3 t + i): the chain runs along it, t on its left
  std::vector<int> rotation;                   // per chain: quarter turns from its left charts to its right ones
  std::vector<int> interior_cut_degree;        // per vertex: cut edges at it, boundary edges not counted
  std::size_t cut_edges = 0;
};

CutChains trace_chains(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const std::vector<Fan>& fans,
                       const std::vector<std::array<char, 3>>& cut, const std::vector<int>& loop_turns,
                       const Matchings& matching) {
  const std::size_t faces = mesh.triangles.size(), vertices = mesh.positions.size();
  CutChains chains;
  std::vector<int>& interior_cut_degree = chains.interior_cut_degree;
  interior_cut_degree.assign(vertices, 0);
  for (std::size_t t = 0; t < faces; ++t)
    for (int i = 0; i < 3; ++i)
      if (cut[t][i] && adjacency.neighbor[t][i] >= 0) ++interior_cut_degree[mesh.triangles[t][i]];
  std::vector<char> node(vertices, 0);
  for (std::size_t v = 0; v < vertices; ++v)
    node[v] = interior_cut_degree[v] > 0 && (interior_cut_degree[v] != 2 || loop_turns[v] != 0 || !fans[v].closed);
  auto& chain_of = chains.chain_of;
  auto& left_side = chains.left_side;
  auto& chain_rotation = chains.rotation;
  chain_of.assign(faces, {-1, -1, -1});
  left_side.assign(faces * 3, 0);
  // Walks a chain from vertex `from` over the cut half-edge (t, i) leaving it.
  auto trace = [&](Index t, int i) {
    const Index chain = Index(chain_rotation.size());
    chain_rotation.push_back(mod4(-matching[t][i]));
    while (true) {
      Index u = adjacency.neighbor[t][i];
      int j = edge_towards(adjacency, u, t);
      chain_of[t][i] = chain_of[u][j] = chain;
      left_side[3 * t + i] = 1;
      ++chains.cut_edges;
      Index v = mesh.triangles[t][(i + 1) % 3];
      if (node[v]) return;
      // The other cut edge at v, leaving it.
      bool found = false;
      for (auto [f, k] : fans[v].faces) {
        if (cut[f][k] && chain_of[f][k] < 0 && adjacency.neighbor[f][k] >= 0) {
          t = f, i = k, found = true;
          break;
        }
        int in = (k + 2) % 3;  // the edge arriving at v
        if (cut[f][in] && chain_of[f][in] < 0 && adjacency.neighbor[f][in] >= 0) {
          // Leave v over the same edge from the neighbour's side.
          Index g = adjacency.neighbor[f][in];
          t = g, i = edge_towards(adjacency, g, f), found = true;
          break;
        }
      }
      if (!found) return;
    }
  };
  auto start_chains_at = [&](Index v) {
    for (auto [f, k] : fans[v].faces) {
      if (cut[f][k] && chain_of[f][k] < 0 && adjacency.neighbor[f][k] >= 0) trace(f, k);
      int in = (k + 2) % 3;
      if (cut[f][in] && chain_of[f][in] < 0 && adjacency.neighbor[f][in] >= 0) {
        Index g = adjacency.neighbor[f][in];
        trace(g, edge_towards(adjacency, g, f));
      }
    }
  };
  for (std::size_t v = 0; v < vertices; ++v)
    if (node[v]) start_chains_at(Index(v));
  for (std::size_t t = 0; t < faces; ++t)  // closed loops with no node on them
    for (int i = 0; i < 3; ++i)
      if (cut[t][i] && chain_of[t][i] < 0 && adjacency.neighbor[t][i] >= 0) {
        node[mesh.triangles[t][i]] = 1;
        start_chains_at(mesh.triangles[t][i]);
      }
  return chains;
}

using SparseForm = std::vector<std::pair<Index, double>>;

// The fan closures, linear in the special variables alone (chain
// translations in the first `translation_columns` columns, then singular
// vertices' (u, v)), solved by Gauss-Jordan elimination. Unit pivots come
// first, translations before vertices, so that eliminated variables stay
// integer combinations of the free ones wherever the closures allow.
struct ClosureElimination {
  std::vector<SparseForm> closure_rows;    // the closures as they were
  std::vector<std::vector<double>> reduced;  // after elimination: x_pivot + sum row[k] x_k = 0
  std::vector<Index> pivot_row;            // per column: its row, or -1 for a free variable
  std::vector<Index> pivots;
};

ClosureElimination eliminate_closures(std::vector<std::vector<double>> rows, Index specials, Index translation_columns) {
  ClosureElimination e;
  std::vector<SparseForm>& closure_rows = e.closure_rows;
  for (const auto& row : rows) {
    SparseForm sparse;
    for (Index k = 0; k < specials; ++k)
      if (row[k] != 0) sparse.push_back({k, row[k]});
    closure_rows.push_back(std::move(sparse));
  }
  std::vector<Index>& pivot_row = e.pivot_row;
  std::vector<Index>& pivots = e.pivots;
  pivot_row.assign(std::size_t(specials), -1);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    auto& row = rows[r];
    Index best = -1;
    int best_rank = -1;
    for (Index col = 0; col < specials; ++col) {
      double a = std::abs(row[col]);
      if (a < 1e-9 || pivot_row[col] >= 0) continue;
      int rank = std::abs(a - 1) < 1e-9 ? (col < translation_columns ? 3 : 2) : 1;
      if (rank > best_rank || (rank == best_rank && a > std::abs(row[best]))) best = col, best_rank = rank;
    }
    if (best < 0) continue;  // a dependent closure
    const double a = row[best];
    for (double& x : row) x /= a;
    for (std::size_t s = 0; s < rows.size(); ++s) {
      if (s == r || std::abs(rows[s][best]) < 1e-12) continue;
      const double f = rows[s][best];
      for (Index col = 0; col < specials; ++col) rows[s][col] -= f * row[col];
    }
    pivot_row[best] = Index(r);
    pivots.push_back(best);
  }
  for (auto& row : rows)
    for (double& x : row)
      if (std::abs(x) < 1e-12) x = 0;

  e.reduced = std::move(rows);
  return e;
}

// Quad size. A field that turns (around curvature no singularity absorbs)
// asks for a (u, v) no map can give, and the least squares fit pays in
// angles. With the field's directions stretched by e^s, the field is the
// frame of a conformal map (u + iv with grad u = e^s d) exactly when
// log f' = s - i theta is holomorphic, so grad s = J grad theta
// (Cauchy-Riemann; J turns a quarter about the normal). On the bunny at
// 5,000 quads the mean corner deviation went from 5.6 to 4.6 degrees with the
// same 58 singularities, and the tiling can afford fewer singularities (the
// merging below) for the turning the scale absorbs (scratch driver).
// Quads may shrink to half the target edge length and grow by a quarter at
// most: larger quads cut off more of a curved surface. Where the surface
// bends more, they grow less: none where the bending within a quad's reach is
// above the 40th percentile (without this rule, and growth capped at 1.15,
// the bunny's largest distance to the input was 0.72% of the diagonal; 0.46%
// with it).
constexpr double kMergeQuads = 5, kMergeAreaFraction = 0.1;
constexpr double kLargestDensity = 2, kLargestQuadGrowth = 1.25, kBentPercentile = 0.4;

// Per face: J grad theta, in 3D, from the field's turn across each edge
// (relative to transport and the matching), fitted over the dual edges.
std::vector<Vector3> scale_gradient(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FaceFrames& frames,
                                    const std::vector<double>& angle, const Matchings& matching) {
  const auto& p = mesh.positions;
  auto centroid = [&](Index t) {
    const auto& tri = mesh.triangles[t];
    return scale(add(add(p[tri[0]], p[tri[1]]), p[tri[2]]), 1.0 / 3);
  };
  std::vector<Vector3> gradient(mesh.triangles.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const auto& tri = mesh.triangles[t];
    const Point3 c = centroid(Index(t));
    // Least squares (dual edge . g = turn) in t's frame.
    double m00 = 0, m01 = 0, m11 = 0, b0 = 0, b1 = 0;
    for (int i = 0; i < 3; ++i) {
      const Index u = adjacency.neighbor[t][i];
      if (u < 0) continue;
      const int j = edge_towards(adjacency, u, Index(t));
      double turn = angle[u] - angle[t] - (frames.edge_angle[u][j] + std::numbers::pi - frames.edge_angle[t][i]) -
                    matching[t][i] * kQuarter;
      turn -= kQuarter * std::round(turn / kQuarter);
      // The dual edge from t's centroid to u's, unfolded into t's plane.
      const Point3 a = p[tri[i]], b = p[tri[(i + 1) % 3]], middle = scale(add(a, b), 0.5);
      const Vector3 along = normalized(sub(b, a), frames.first[t]);
      const Vector3 to_u = sub(centroid(u), middle);
      const double x = dot(to_u, along), y = norm(sub(to_u, scale(along, x)));
      Vector3 outwards = cross(along, frames.normal[t]);
      if (dot(outwards, sub(middle, c)) < 0) outwards = scale(outwards, -1);
      const Vector3 dual = add(sub(middle, c), add(scale(along, x), scale(outwards, y)));
      const double dx = dot(dual, frames.first[t]), dy = dot(dual, frames.second[t]);
      m00 += dx * dx, m01 += dx * dy, m11 += dy * dy, b0 += dx * turn, b1 += dy * turn;
    }
    // A face with one neighbour fixes g along one direction only: a small
    // pull to zero, relative to the face's own scale, settles the other.
    const double ridge = 1e-9 * (m00 + m11) + 1e-300;
    m00 += ridge, m11 += ridge;
    const double det = m00 * m11 - m01 * m01;
    const double gx = (m11 * b0 - m01 * b1) / det, gy = (m00 * b1 - m01 * b0) / det;
    gradient[t] = add(scale(frames.first[t], -gy), scale(frames.second[t], gx));
  }
  return gradient;
}

// The piecewise linear s minimising sum_t area |grad s - gradient_t|^2, as
// per-face means; empty if the system cannot be solved.
std::vector<double> integrate_scale(const TriangleMesh& mesh, const std::vector<Vector3>& gradient,
                                    const FaceFrames& frames) {
  const std::size_t vertices = mesh.positions.size();
  const auto& p = mesh.positions;
  std::vector<Eigen::Triplet<double>> entries;
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(Eigen::Index(vertices));
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const auto& tri = mesh.triangles[t];
    const std::array<double, 3> w = half_cotangents(mesh, tri);
    for (int k = 0; k < 3; ++k) {
      const Index v1 = tri[(k + 1) % 3], v2 = tri[(k + 2) % 3];
      entries.emplace_back(v1, v1, w[k]), entries.emplace_back(v2, v2, w[k]);
      entries.emplace_back(v1, v2, -w[k]), entries.emplace_back(v2, v1, -w[k]);
      const Vector3 towards = cross(frames.normal[t], sub(p[v2], p[v1]));  // 2 area grad(hat_k)
      rhs(tri[k]) += 0.5 * dot(towards, gradient[t]);
    }
  }
  double diagonal = 0;
  for (const auto& e : entries)
    if (e.row() == e.col()) diagonal += std::abs(e.value());
  diagonal /= double(std::max<std::size_t>(vertices, 1));
  // s is defined up to a constant (per component): a tiny pull to zero.
  for (std::size_t v = 0; v < vertices; ++v) entries.emplace_back(Index(v), Index(v), 1e-8 * diagonal + 1e-300);
  const auto size = Eigen::Index(vertices);
  Eigen::SparseMatrix<double> system(size, size);
  system.setFromTriplets(entries.begin(), entries.end());
  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> cholesky(system);
  if (cholesky.info() != Eigen::Success) return {};
  const Eigen::VectorXd s = cholesky.solve(rhs);
  if (!s.allFinite()) return {};
  std::vector<double> face_s(mesh.triangles.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const auto& tri = mesh.triangles[t];
    face_s[t] = (s(tri[0]) + s(tri[1]) + s(tri[2])) / 3;
  }
  return face_s;
}

// Per face: the largest bending (sum of |dihedral| x edge length over area)
// within `rings` rings of faces.
std::vector<double> bending_nearby(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FaceFrames& frames,
                                   const std::vector<double>& area, int rings) {
  const std::size_t n = mesh.triangles.size();
  const auto dihedral = dihedral_angles(mesh, adjacency, frames);
  std::vector<double> bend(n, 0.0);
  for (std::size_t t = 0; t < n; ++t) {
    const auto& tri = mesh.triangles[t];
    for (int i = 0; i < 3; ++i)
      bend[t] += std::abs(dihedral[t][i]) * norm(sub(mesh.positions[tri[(i + 1) % 3]], mesh.positions[tri[i]]));
    bend[t] = area[t] > 0 && std::isfinite(bend[t]) ? bend[t] / area[t] : 0;  // degenerate faces say nothing
  }
  std::vector<double> next;
  for (int ring = 0; ring < rings; ++ring) {
    next = bend;
    for (std::size_t t = 0; t < n; ++t)
      for (Index u : adjacency.neighbor[t])
        if (u >= 0) next[t] = std::max(next[t], bend[u]);
    bend.swap(next);
  }
  return bend;
}

// Per face, the target's isoline density relative to 1 / target edge length:
// e^s within the bounds above, scaled so that the quad count (the integral of
// the density squared) is the target's, then raised to 1 in bent regions
// (a few percent more quads: the bunny at 5,000 gets 5,313). All ones if s
// cannot be found.
std::vector<double> quad_density(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FaceFrames& frames,
                                 const std::vector<double>& angle, const Matchings& matching, double target_edge_length) {
  const std::size_t n = mesh.triangles.size();
  std::vector<double> density(n, 1.0);
  const std::vector<double> s = integrate_scale(mesh, scale_gradient(mesh, adjacency, frames, angle, matching), frames);
  if (s.empty() || n == 0) return density;
  std::vector<double> area(n);
  double total = 0;
  for (std::size_t t = 0; t < n; ++t) {
    area[t] = triangle_area(mesh, mesh.triangles[t]);
    total += area[t];
  }
  if (!(total > 0)) return density;
  // The shift that keeps the quad count, found with the bounds applied (a
  // few fixed-point rounds: the clamp moves little of the area).
  const double low = -std::log(kLargestQuadGrowth), high = std::log(kLargestDensity);
  double shift = 0;
  for (std::size_t t = 0; t < n; ++t) shift += area[t] * s[t];
  shift /= total;
  for (int round = 0; round < 3; ++round) {
    double quads = 0;
    for (std::size_t t = 0; t < n; ++t) quads += area[t] * std::exp(2 * std::clamp(s[t] - shift, low, high));
    shift += 0.5 * std::log(quads / total);
  }
  for (std::size_t t = 0; t < n; ++t) density[t] = std::exp(std::clamp(s[t] - shift, low, high));
  // Bent regions: a quad grows less where the surface bends more.
  const int rings = int(std::clamp(std::round(target_edge_length / std::max(mean_edge_length(mesh), 1e-300)), 1.0, 16.0));
  const std::vector<double> bend = bending_nearby(mesh, adjacency, frames, area, rings);
  std::vector<double> sorted(bend);
  const std::size_t at = std::min(n - 1, std::size_t(kBentPercentile * double(n)));
  std::nth_element(sorted.begin(), sorted.begin() + std::ptrdiff_t(at), sorted.end());
  const double reference = sorted[at];
  if (reference > 0)
    for (std::size_t t = 0; t < n; ++t) density[t] = std::max(density[t], std::min(1.0, std::sqrt(bend[t] / reference)));
  return density;
}

}  // namespace

SeamlessParameterization seamless_parameterization(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                                                   const FaceFrames& frames, const CrossField& field,
                                                   double target_edge_length, Progress& progress) {
  const std::size_t faces = mesh.triangles.size(), vertices = mesh.positions.size();
  SeamlessParameterization result;
  std::vector<double> angle = field.angle;

  // Comb over a spanning tree, cancel close pairs of opposite singularities,
  // smooth the angles for the matchings left; then the singular vertices.
  Matchings matching = nearest_matchings(adjacency, frames, angle);
  auto in_tree = comb(adjacency, angle, matching, [](Index, int) { return true; });
  auto rotation_across = [&](Index t, int i) { return mod4(-matching[t][i]); };
  std::vector<Fan> fans(vertices);
  for (std::size_t v = 0; v < vertices; ++v)
    if (adjacency.vertex_start[v] != adjacency.vertex_start[v + 1]) fans[v] = fan_around(mesh, adjacency, Index(v));
  auto fan_turns = [&](Index v) {
    if (!fans[v].closed) return 0;
    int turns = 0;
    for (auto [t, k] : fans[v].faces) turns += rotation_across(t, (k + 2) % 3);
    return mod4(turns);
  };
  SingularityEditor editor(mesh, adjacency, frames, fans, angle, matching);
  result.split_singularities = editor.split_large(target_edge_length);
  // Close singularities of opposite sign merge: within five quads' width, or
  // a tenth of the square root of the area on coarse tilings (where five
  // quads span much of the model: the genus-2 eight at 1,000 quads got a
  // mean corner deviation of 12.8 degrees, against 6.5 with the cap).
  // At 5,000 quads: two quads' width left 58 singularities on the bunny;
  // five, with the quad density above, 28, and the mean corner deviation went
  // from 5.6 to 5.5 degrees. Half a quad left 80 on the bunny, one quad 76.
  // Faces of 8 and 12 sides that two quads gave on fandisk and the head went
  // when the contouring ordered isolines by the charts.
  const double merge_length = std::min(kMergeQuads * target_edge_length, kMergeAreaFraction * std::sqrt(surface_area(mesh)));
  const int merge_rings = int(std::clamp(std::ceil(merge_length / std::max(mean_edge_length(mesh), 1e-300)), 1.0, 64.0));
  for (int pass = 0; pass < 4; ++pass) {
    std::size_t moved = editor.merge_close(merge_rings);
    result.merged_singularities += moved;
    if (moved == 0) break;
  }
  // After a split the old angles wind the wrong way around the new
  // singularities: pull towards them only a little then.
  if (result.merged_singularities + result.split_singularities > 0)
    smooth_angles(mesh, adjacency, frames, field.constrained, matching, angle, result.split_singularities > 0 ? 1e-3 : 0.05);
  std::vector<int> loop_turns(vertices, 0);  // the index mod 1, in quarter turns: what the cut graph sees
  for (std::size_t v = 0; v < vertices; ++v) {
    loop_turns[v] = fan_turns(Index(v));
    if (loop_turns[v] != mod4(editor.quarters[v])) throw std::runtime_error("matchings and field index disagree");
  }
  for (std::size_t v = 0; v < vertices; ++v)
    if (loop_turns[v] != 0) {
      ++result.singularities;
      result.singular_vertices.push_back(Index(v));
    }

  std::vector<std::array<char, 3>> cut = cut_graph(mesh, adjacency, fans, in_tree, loop_turns);
  // Re-comb over the uncut edges: the cut surface is a disk per component,
  // so every uncut edge then has no turn.
  comb(adjacency, angle, matching, [&](Index t, int i) { return !cut[t][i]; });


  const CutChains cut_chains = trace_chains(mesh, adjacency, fans, cut, loop_turns, matching);
  const auto& chain_of = cut_chains.chain_of;
  const auto& left_side = cut_chains.left_side;
  const auto& chain_rotation = cut_chains.rotation;
  const auto& interior_cut_degree = cut_chains.interior_cut_degree;
  result.cut_edges = cut_chains.cut_edges;
  const Index chains = Index(chain_rotation.size());
  result.chains = std::size_t(chains);

  progress.report("cut graph", 0.1, {{"singularities", double(result.singularities)},
                                     {"cut_edges", double(result.cut_edges)}, {"chains", double(chains)}});
  // Every corner's value in terms of its vertex's (u, v) and the chain
  // translations; closing the fan of a cut vertex gives its constraint.
  auto crossing = [&](Index t, int i) {
    Crossing c;
    c.chain = chain_of[t][i];
    if (c.chain < 0) return c;
    c.rotation = chain_rotation[c.chain];
    c.from_left = left_side[3 * t + i];
    return c;
  };
  std::vector<std::array<CornerValue, 3>> corner(faces);
  struct Closure {
    Index vertex;
    CornerValue value;  // rotate(x, turns) + terms = x
  };
  std::vector<Closure> closures;
  for (std::size_t v = 0; v < vertices; ++v) {
    if (fans[v].faces.empty()) continue;
    CornerValue value;
    for (auto [t, k] : fans[v].faces) {
      corner[t][k] = value;
      apply(value, crossing(t, (k + 2) % 3));
    }
    if (fans[v].closed && (value.turns != 0 || !value.terms.empty())) closures.push_back({Index(v), value});
  }

  // Special variables: chain translations, then singular vertices' (u, v);
  // all of them must be integers. The closures, linear in them alone, are
  // solved by Gauss-Jordan elimination, preferring unit pivots so that the
  // eliminated ones stay integer combinations of the free ones.
  std::vector<Index> singular_index(vertices, -1);
  Index singular_count = 0;
  for (std::size_t v = 0; v < vertices; ++v)
    if (loop_turns[v] != 0) singular_index[v] = singular_count++;
  const Index specials = 2 * (chains + singular_count);
  auto singular_column = [&](Index v) { return 2 * (chains + singular_index[v]); };
  std::vector<std::vector<double>> rows;
  for (const Closure& c : closures) {
    for (int r = 0; r < 2; ++r) {
      std::vector<double> row(specials, 0.0);
      if (c.value.turns != 0) {
        if (singular_index[c.vertex] < 0) throw std::runtime_error("a turning fan at a regular vertex");
        auto coefficients = rotation_row(c.value.turns, r);
        Index col = singular_column(c.vertex);
        row[col] += coefficients[0] - (r == 0);
        row[col + 1] += coefficients[1] - (r == 1);
      }
      for (const Term& term : c.value.terms) {
        auto coefficients = rotation_row(term.turns, r);
        row[2 * term.chain] += term.sign * coefficients[0];
        row[2 * term.chain + 1] += term.sign * coefficients[1];
      }
      rows.push_back(std::move(row));
    }
  }
  const ClosureElimination elimination = eliminate_closures(std::move(rows), specials, 2 * chains);
  const auto& closure_rows = elimination.closure_rows;
  const auto& pivot_row = elimination.pivot_row;
  const auto& pivots = elimination.pivots;
  rows = elimination.reduced;
  // Pivot specials as integer combinations of the free ones, sparse.
  std::vector<SparseForm> pivot_form(specials);
  for (Index col : pivots)
    for (Index k = 0; k < specials; ++k)
      if (k != col && rows[pivot_row[col]][k] != 0) pivot_form[col].push_back({k, -rows[pivot_row[col]][k]});

  // Unknowns: (u, v) of every regular vertex, then every special variable.
  // The closures hold through a stiff penalty while the continuous problem
  // is solved (substituting the eliminated variables would fill the matrix);
  // the final integer values come from the elimination, exactly.
  std::vector<Index> vertex_unknown(vertices, -1);
  Index unknowns = 0;
  for (std::size_t v = 0; v < vertices; ++v)
    if (singular_index[v] < 0 && !fans[v].faces.empty()) vertex_unknown[v] = unknowns, unknowns += 2;
  const Index first_special = unknowns;
  unknowns += specials;
  result.integer_variables = std::size_t(specials) - pivots.size();

  auto corner_form = [&](Index v, const CornerValue& value, int r) {
    SparseForm form;
    auto coefficients = rotation_row(value.turns, r);
    Index x = vertex_unknown[v] >= 0 ? vertex_unknown[v] : first_special + singular_column(v);
    if (coefficients[0] != 0) form.push_back({x, coefficients[0]});
    if (coefficients[1] != 0) form.push_back({x + 1, coefficients[1]});
    for (const Term& term : value.terms) {
      auto c = rotation_row(term.turns, r);
      if (c[0] != 0) form.push_back({first_special + 2 * term.chain, term.sign * c[0]});
      if (c[1] != 0) form.push_back({first_special + 2 * term.chain + 1, term.sign * c[1]});
    }
    return form;
  };

  // sum_f area |grad X - g|^2 = X^T H X - 2 b^T X + const, with g the
  // field's two directions over the target edge length. Each face's terms
  // are kept apart so that its weight can change (stiffening, below).
  std::vector<Eigen::Triplet<double>> face_entries;
  std::vector<Index> entry_face;
  std::vector<std::tuple<Index, double, Index>> face_rhs;  // (row, value, face)
  std::vector<std::array<std::array<SparseForm, 2>, 3>> face_forms(faces);
  std::vector<std::array<double, 4>> target_jacobian(faces);  // per face: s R(theta) in its frame, row-major
  std::vector<double> density = quad_density(mesh, adjacency, frames, angle, matching, target_edge_length);
  for (double& d : density) d /= target_edge_length;
  if (!density.empty())
    result.density_range = {*std::min_element(density.begin(), density.end()) * target_edge_length,
                            *std::max_element(density.begin(), density.end()) * target_edge_length};
  for (std::size_t t = 0; t < faces; ++t) {
    const auto& tri = mesh.triangles[t];
    auto& forms = face_forms[t];
    for (int k = 0; k < 3; ++k)
      for (int r = 0; r < 2; ++r) forms[k][r] = corner_form(tri[k], corner[t][k], r);
    const double c = std::cos(angle[t]), sn = std::sin(angle[t]);
    const Vector3 direction = add(scale(frames.first[t], c), scale(frames.second[t], sn));
    const Vector3 gu = scale(direction, density[t]), gv = scale(cross(frames.normal[t], direction), density[t]);
    target_jacobian[t] = {density[t] * c, density[t] * sn, -density[t] * sn, density[t] * c};
    const std::array<double, 3> weight = half_cotangents(mesh, tri);
    for (int k = 0; k < 3; ++k) {
      const double w = weight[k];
      for (int r = 0; r < 2; ++r) {
        SparseForm d = forms[(k + 1) % 3][r];
        for (auto [col, coefficient] : forms[(k + 2) % 3][r]) d.push_back({col, -coefficient});
        for (auto [i, ci] : d)
          for (auto [j, cj] : d) face_entries.emplace_back(i, j, w * ci * cj), entry_face.push_back(Index(t));
      }
      Vector3 opposite = sub(mesh.positions[tri[(k + 2) % 3]], mesh.positions[tri[(k + 1) % 3]]);
      Vector3 towards = cross(frames.normal[t], opposite);  // 2 area grad(hat_k)
      const double cu = 0.5 * dot(towards, gu), cv = 0.5 * dot(towards, gv);
      for (auto [col, coefficient] : forms[k][0]) face_rhs.emplace_back(col, coefficient * cu, Index(t));
      for (auto [col, coefficient] : forms[k][1]) face_rhs.emplace_back(col, coefficient * cv, Index(t));
    }
  }
  double diagonal = 0;
  for (const auto& e : face_entries)
    if (e.row() == e.col()) diagonal += std::abs(e.value());
  diagonal /= double(std::max<Index>(unknowns, 1));
  std::vector<Eigen::Triplet<double>> fixed_entries;  // the same whatever the face weights
  for (Index i = 0; i < unknowns; ++i) fixed_entries.emplace_back(i, i, 1e-9 * diagonal);
  const double stiff = 1e4 * diagonal;
  for (const auto& row : closure_rows)
    for (auto [i, ci] : row)
      for (auto [j, cj] : row) fixed_entries.emplace_back(first_special + i, first_special + j, stiff * ci * cj);

  // Creases and boundaries become isolines: along each such edge the
  // coordinate across it (the one the field does not follow there) is pulled
  // to one value (softly, see kCreaseWeight), and that value is an integer,
  // rounded once per chain of crease edges (its vertices with no cut, where
  // the coordinate is a plain unknown).
  struct CreaseEnd {
    Index vertex;
    int root_axis;  // the vertex's own coordinate that is constant along the crease
  };
  std::vector<CreaseEnd> crease_ends;
  std::vector<Index> crease_integer;  // unknowns to round
  {
    std::vector<std::pair<Index, int>> crease_edges;
    for (std::size_t t = 0; t < faces; ++t)
      for (int i = 0; i < 3; ++i) {
        Index u = adjacency.neighbor[t][i];
        if (!field.feature[t][i] || (u >= 0 && u < Index(t))) continue;
        crease_edges.push_back({Index(t), i});
      }
    std::vector<char> held(crease_edges.size(), 0);
    std::vector<Index> group(crease_edges.size());
    for (std::size_t e = 0; e < group.size(); ++e) group[e] = Index(e);
    std::function<Index(Index)> find = [&](Index e) { return group[e] == e ? e : group[e] = find(group[e]); };
    std::unordered_map<std::int64_t, Index> edge_at;  // (vertex, its coordinate) -> a crease edge holding it
    for (std::size_t e = 0; e < crease_edges.size(); ++e) {
      auto [t, i] = crease_edges[e];
      const double across = frames.edge_angle[t][i] - angle[t];
      // Along the field's u direction, v is constant: axis 1; else axis 0.
      // A crease the field crosses at an angle (where creases meet at
      // other than a right angle) cannot be an isoline.
      const int axis = std::abs(std::cos(across)) > std::abs(std::sin(across)) ? 1 : 0;
      if (std::max(std::abs(std::cos(across)), std::abs(std::sin(across))) < std::cos(kCreaseMisalignment)) continue;
      held[e] = 1;
      const Index a = mesh.triangles[t][i], b = mesh.triangles[t][(i + 1) % 3];
      SparseForm d = corner_form(a, corner[t][i], axis);
      for (auto [col, c] : corner_form(b, corner[t][(i + 1) % 3], axis)) d.push_back({col, -c});
      for (auto [r, cr] : d)
        for (auto [q, cq] : d) fixed_entries.emplace_back(r, q, (adjacency.neighbor[t][i] < 0 ? kBoundaryWeight : kCreaseWeight) * diagonal * cr * cq);
      for (auto [v, k] : {std::pair{a, i}, std::pair{b, (i + 1) % 3}}) {
        const int root_axis = axis ^ (corner[t][k].turns & 1);
        if (vertex_unknown[v] >= 0) crease_ends.push_back({v, root_axis});
        // Edges holding the same coordinate of a shared vertex hold one
        // value: one integer for them all (a crease turning a corner
        // changes coordinate and starts another).
        auto [it, fresh] = edge_at.emplace(2 * std::int64_t(v) + root_axis, Index(e));
        if (!fresh) group[find(Index(e))] = find(it->second);
      }
    }
    // Only chains of a few quads' length get an integer: a short one is
    // held straight by its equalities but may sit between isolines.
    std::unordered_map<Index, double> chain_length;
    for (std::size_t e = 0; e < crease_edges.size(); ++e) {
      auto [t, i] = crease_edges[e];
      if (held[e]) chain_length[find(Index(e))] += norm(sub(mesh.positions[mesh.triangles[t][(i + 1) % 3]], mesh.positions[mesh.triangles[t][i]]));
    }
    std::unordered_map<Index, std::size_t> chosen;  // chain -> its integer
    for (std::size_t e = 0; e < crease_edges.size(); ++e) {
      if (!held[e] || chosen.count(find(Index(e))) || chain_length[find(Index(e))] < 2 * target_edge_length) continue;
      auto [t, i] = crease_edges[e];
      for (int k : {i, (i + 1) % 3}) {
        const Index v = mesh.triangles[t][k];
        if (vertex_unknown[v] < 0 || interior_cut_degree[v] != 0) continue;
        const double across = frames.edge_angle[t][i] - angle[t];
        const int axis = std::abs(std::cos(across)) > std::abs(std::sin(across)) ? 1 : 0;
        chosen[find(Index(e))] = crease_integer.size();
        crease_integer.push_back(vertex_unknown[v] + axis);
        break;
      }
    }
  }
  // Tips: a vertex where the surface closes in like a cone sharper than a
  // cube's corner, or opens into as deep a saddle (angle defect beyond a
  // quarter turn either way), and that is not singular gets integer (u, v)
  // (both coordinates, or the one a crease does not already hold), so a
  // tiling vertex lands on it: a quad across it would cut the tip off. The
  // Max Planck head's spikes (defects of 137 degrees) were 0.8 quads from
  // any tiling vertex and its largest distance to the input (0.86% of the
  // diagonal at 5,000 quads; 0.70% with its tips pinned).
  std::vector<Index> tips;
  {
    constexpr double kTipDefect = std::numbers::pi / 2;
    std::vector<double> angle_sum(vertices, 0.0);
    for (const auto& tri : mesh.triangles)
      for (int k = 0; k < 3; ++k) {
        const Vector3 a = sub(mesh.positions[tri[(k + 1) % 3]], mesh.positions[tri[k]]);
        const Vector3 b = sub(mesh.positions[tri[(k + 2) % 3]], mesh.positions[tri[k]]);
        angle_sum[tri[k]] += std::atan2(norm(cross(a, b)), dot(a, b));
      }
    std::set<Index> held(crease_integer.begin(), crease_integer.end());
    // A cut through the vertex is no obstacle: the chains' translations
    // end up integers, so integer (u, v) in its own chart is integer in all.
    // Two tips closer than a quad would share an integer point (a spike
    // next to a deep saddle): the sharper one is kept.
    std::vector<std::pair<double, Index>> candidates;
    for (std::size_t v = 0; v < vertices; ++v) {
      const double defect = std::abs(2 * std::numbers::pi - angle_sum[v]);
      if (fans[v].closed && vertex_unknown[v] >= 0 && defect > kTipDefect) candidates.push_back({-defect, Index(v)});
    }
    std::sort(candidates.begin(), candidates.end());
    for (auto [negative_defect, v] : candidates) {
      bool apart = true;
      for (Index w : tips) apart = apart && norm(sub(mesh.positions[v], mesh.positions[w])) >= target_edge_length;
      if (!apart) continue;
      for (int axis = 0; axis < 2; ++axis)
        if (!held.count(vertex_unknown[v] + axis)) crease_integer.push_back(vertex_unknown[v] + axis);
      tips.push_back(v);
    }
    result.tips = tips.size();
  }
  std::vector<double> crease_value(crease_integer.size(), std::nan(""));
  result.integer_variables += crease_integer.size();

  std::vector<double> face_weight(faces, 1.0);
  Eigen::SparseMatrix<double> system(unknowns, unknowns);
  Eigen::VectorXd b(unknowns), base_diagonal;
  std::vector<Index> diagonal_entry(unknowns, -1);
  std::optional<PinnedSolver> solver;  // one analysis for every solve
  auto assemble_rhs = [&]() {
    b.setZero();
    for (auto [row, value, face] : face_rhs) b(row) += face_weight[face] * value;
  };
  auto assemble = [&]() {
    std::vector<Eigen::Triplet<double>> all(fixed_entries);
    all.reserve(fixed_entries.size() + face_entries.size());
    for (std::size_t e = 0; e < face_entries.size(); ++e) {
      const auto& x = face_entries[e];
      all.emplace_back(x.row(), x.col(), face_weight[entry_face[e]] * x.value());
    }
    system.setFromTriplets(all.begin(), all.end());
    assemble_rhs();
    // A fixed variable is pinned by a stiffer penalty on its diagonal: the
    // pattern stays, so one symbolic factorisation serves every solve.
    for (Index col = 0; col < unknowns; ++col)
      for (Eigen::SparseMatrix<double>::InnerIterator it(system, col); it; ++it)
        if (it.row() == col) diagonal_entry[col] = Index(&it.valueRef() - system.valuePtr());
    base_diagonal = system.diagonal();
    if (!solver) solver.emplace(system);
  };
  assemble();
  const double pin = 1e7 * diagonal;

  std::vector<double> fixed(specials, std::nan(""));
  Eigen::VectorXd solution = Eigen::VectorXd::Zero(unknowns);
  bool factorized = false;  // the solver holds the factor of the last solve's system
  // Every pinnable unknown with its value (NaN while free).
  auto for_each_pinnable = [&](auto&& visit) {
    for (Index k = 0; k < specials; ++k) visit(first_special + k, fixed[k]);
    for (std::size_t k = 0; k < crease_integer.size(); ++k) visit(crease_integer[k], crease_value[k]);
  };
  // b plus the pins' pull towards their values.
  auto pinned_rhs = [&]() {
    Eigen::VectorXd rhs = b;
    for_each_pinnable([&](Index i, double value) {
      if (!std::isnan(value)) rhs(i) += pin * value;
    });
    return rhs;
  };
  // The face weights the solver's factor holds; `system` is behind them
  // after a reweighting by factor update (assembled again before it is
  // factorized afresh).
  std::vector<double> factored_weight = face_weight;
  bool system_behind = false;
  auto solve_with_fixed = [&]() {
    if (system_behind || face_weight != factored_weight) {
      assemble();
      system_behind = false;
    }
    factored_weight = face_weight;
    for_each_pinnable([&](Index i, double value) {
      system.valuePtr()[diagonal_entry[i]] = base_diagonal(i) + (std::isnan(value) ? 0 : pin);
    });
    const Eigen::VectorXd rhs = pinned_rhs();
    factorized = solver->factorize(system);
    if (factorized) solution = solver->solve(rhs);
    if (!factorized || !solution.allFinite()) {
      factorized = false;
      Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(system);
      solution = ldlt.solve(rhs);
      if (ldlt.info() != Eigen::Success || !solution.allFinite())
        throw std::runtime_error("the parameterization system could not be solved");
    }
  };
  // A face's energy as a sum of squares: area |grad X|^2 over the face
  // frame's two axes, for each of u and v (the sum of its half-cotangent
  // terms), so that a heavier weight on it is a rank-4 update of the factor.
  auto face_gradient_columns = [&](std::size_t t, double scale_by, std::vector<PinnedSolver::Column>& columns) {
    const auto& tri = mesh.triangles[t];
    const double twice_area = norm(cross(sub(mesh.positions[tri[1]], mesh.positions[tri[0]]), sub(mesh.positions[tri[2]], mesh.positions[tri[0]])));
    if (!(twice_area > 0)) return;
    const double factor = scale_by / std::sqrt(2 * twice_area);  // sqrt(area) / (2 area) = 1 / sqrt(2 twice_area)
    for (const Vector3& axis : {frames.first[t], frames.second[t]})
      for (int r = 0; r < 2; ++r) {
        PinnedSolver::Column column;
        for (int k = 0; k < 3; ++k) {
          const Vector3 opposite = sub(mesh.positions[tri[(k + 2) % 3]], mesh.positions[tri[(k + 1) % 3]]);
          const double along = factor * dot(cross(frames.normal[t], opposite), axis);  // sqrt(area) grad(hat_k) . axis
          for (auto [col, coefficient] : face_forms[t][k][r]) column.push_back({col, along * coefficient});
        }
        columns.push_back(std::move(column));
      }
  };
  // A solve after face weights grew: the factor is updated by the weight
  // increments (the pins are unchanged), else a fresh factorization. An
  // update costs about a millisecond a column on the bunny's 70K unknowns,
  // a refactorization a third of a second: past unknowns / 200 columns
  // (four per face), refactorizing is cheaper.
  auto solve_reweighted = [&]() {
    std::size_t reweighted = 0;
    for (std::size_t t = 0; t < faces; ++t) reweighted += face_weight[t] > factored_weight[t];
    if (factorized && 4 * reweighted <= std::size_t(unknowns) / 200) {
      std::vector<PinnedSolver::Column> columns;
      for (std::size_t t = 0; t < faces; ++t)
        if (face_weight[t] > factored_weight[t]) {
          face_gradient_columns(t, std::sqrt(face_weight[t] - factored_weight[t]), columns);
          factored_weight[t] = face_weight[t];
        }
      solver->add_products(columns);
      system_behind = true;
      assemble_rhs();
      solution = solver->solve(pinned_rhs());
      if (solution.allFinite()) return;
    }
    solve_with_fixed();  // a fresh factorization, with its LDLT fallback
  };
  // Local stiffening (Bommes et al. 2009, section 4.2): faces whose (u, v)
  // image is folded or far from the field's frame weigh more in the next
  // solve, which pulls the image of a singularity's fan open. Returns the
  // folded faces left.
  // `first_solve`: how the first pass solves (the final stiffening starts
  // from the rounding's updated factor).
  auto stiffen = [&](int passes, const std::function<void()>& first_solve) {
    std::size_t folded = 0;
    for (int pass = 0; pass <= passes; ++pass) {
      if (pass == 0) first_solve();
      else solve_reweighted();
      folded = 0;
      bool changed = false;
      for (std::size_t t = 0; t < faces; ++t) {
        std::array<UV, 3> q;
        for (int k = 0; k < 3; ++k)
          for (int r = 0; r < 2; ++r) {
            double x = 0;
            for (auto [col, c] : face_forms[t][k][r]) x += c * solution(col);
            q[k][r] = x;
          }
        // Jacobian of the (u, v) map in the face frame, against its target.
        const auto& tri = mesh.triangles[t];
        const Vector3 e1 = sub(mesh.positions[tri[1]], mesh.positions[tri[0]]), e2 = sub(mesh.positions[tri[2]], mesh.positions[tri[0]]);
        const double x1 = dot(e1, frames.first[t]), x2 = dot(e2, frames.first[t]), y2 = dot(e2, frames.second[t]);
        const double du1 = q[1][0] - q[0][0], du2 = q[2][0] - q[0][0], dv1 = q[1][1] - q[0][1], dv2 = q[2][1] - q[0][1];
        // J [x1 x2; 0 y2] = [du1 du2; dv1 dv2]
        const double j00 = du1 / x1, j01 = (du2 - j00 * x2) / y2, j10 = dv1 / x1, j11 = (dv2 - j10 * x2) / y2;
        const auto& g = target_jacobian[t];
        const double error = std::hypot(std::hypot(j00 - g[0], j01 - g[1]), std::hypot(j10 - g[2], j11 - g[3])) / density[t];
        const bool fold = !(j00 * j11 - j01 * j10 > 0);
        folded += fold;
        if (pass < passes && (fold || error > 1)) {
          face_weight[t] *= 1 + std::min(error, 4.0);
          changed = true;
        }
      }
      if (folded == 0 || !changed || pass == passes) break;
    }
    return folded;
  };
  auto pivot_value = [&](Index col) {
    double value = 0;
    for (auto [k, c] : pivot_form[col]) value += c * fixed[k];
    return value;
  };
  constexpr int kStiffeningPasses = 4;
  stiffen(kStiffeningPasses, solve_with_fixed);
  // Greedy rounding: fix the free integer variables nearest to integers (a
  // third of those left, at least), solve again. The system only gains pins
  // now: each batch updates the factor of the last solve's system.
  // (A system the factorization refused goes the slow way.)
  auto solve_with_new_pins = [&](const std::vector<Index>& pinned) {
    if (!factorized) return solve_with_fixed();
    std::vector<std::pair<Index, double>> increments;
    for (Index i : pinned) increments.push_back({i, pin});
    solver->add_to_diagonal(increments);
    solution = solver->solve(pinned_rhs());
    if (!solution.allFinite()) solve_with_fixed();  // a fresh factorization, with its LDLT fallback
  };
  while (true) {
    ++result.rounding_rounds;
    progress.check_cancelled();
    std::vector<std::pair<double, Index>> open;  // (distance to an integer, special or specials + crease integer)
    for (Index k = 0; k < specials; ++k)
      if (pivot_row[k] < 0 && std::isnan(fixed[k])) {
        double x = solution(first_special + k);
        open.push_back({std::abs(x - std::round(x)), k});
      }
    for (std::size_t k = 0; k < crease_integer.size(); ++k)
      if (std::isnan(crease_value[k])) {
        double x = solution(crease_integer[k]);
        open.push_back({std::abs(x - std::round(x)), specials + Index(k)});
      }
    progress.report("rounding", std::min(0.9, 0.2 + 0.1 * double(result.rounding_rounds)),
                    {{"integer_variables", double(result.integer_variables)},
                     {"rounded", double(result.integer_variables - open.size())}});
    if (open.empty()) break;
    std::sort(open.begin(), open.end());
    std::size_t batch = std::max<std::size_t>((open.size() + 2) / 3, 1);
    while (batch < open.size() && open[batch].first < 0.1) ++batch;
    std::vector<Index> pinned;
    for (std::size_t k = 0; k < batch; ++k) {
      const Index id = open[k].second;
      if (id < specials) {
        fixed[id] = std::round(solution(first_special + id));
        pinned.push_back(first_special + id);
      } else {
        crease_value[id - specials] = std::round(solution(crease_integer[id - specials]));
        pinned.push_back(crease_integer[id - specials]);
      }
    }
    solve_with_new_pins(pinned);
  }
  // Eliminated variables with a fractional coefficient (a closure around a
  // singular vertex with no chain left to absorb it) may come out fractional:
  // move free variables by one until every one is an integer.
  auto fractional_pivots = [&]() {
    std::size_t count = 0;
    for (Index col : pivots) count += !near_integer(pivot_value(col));
    return count;
  };
  for (std::size_t left = fractional_pivots(), attempts = 0; left > 0 && attempts < 64; ++attempts) {
    std::size_t best = left;
    Index best_variable = -1;
    double best_step = 0;
    for (Index k = 0; k < specials && best > 0; ++k) {
      if (pivot_row[k] >= 0) continue;
      for (double step : {1.0, -1.0}) {
        fixed[k] += step;
        std::size_t now = fractional_pivots();
        fixed[k] -= step;
        if (now < best) best = now, best_variable = k, best_step = step;
      }
    }
    if (best_variable < 0) break;
    fixed[best_variable] += best_step;
    left = best;
  }
  progress.report("parity", 0.95);
  if (fractional_pivots() > 0) throw std::runtime_error("no integer translations close the cut graph");
  std::vector<Index> pivot_columns;
  for (Index col : pivots) {
    fixed[col] = std::round(pivot_value(col));
    pivot_columns.push_back(first_special + col);
  }
  // With every integer fixed, stiffen again: rounding folds faces too.
  stiffen(kStiffeningPasses, [&] { solve_with_new_pins(pivot_columns); });
  ++result.rounding_rounds;

  // Values: vertex (u, v) and chain translations, then every corner.
  std::vector<UV> vertex_uv(vertices, UV{0, 0});
  std::vector<UV> translation(std::size_t(chains), UV{0, 0});
  auto special_value = [&](Index col) { return fixed[col]; };
  for (Index j = 0; j < chains; ++j) translation[j] = {special_value(2 * j), special_value(2 * j + 1)};
  for (std::size_t v = 0; v < vertices; ++v) {
    if (vertex_unknown[v] >= 0) vertex_uv[v] = {snap(solution(vertex_unknown[v])), snap(solution(vertex_unknown[v] + 1))};
    else if (singular_index[v] >= 0) vertex_uv[v] = {special_value(singular_column(Index(v))), special_value(singular_column(Index(v)) + 1)};
  }
  // Tips are pinned to integers: exactly.
  for (Index v : tips) vertex_uv[v] = {std::round(vertex_uv[v][0]), std::round(vertex_uv[v][1])};
  // Crease vertices the pull brought within 1e-2 of a quad of their integer
  // isoline sit on it exactly.
  for (const CreaseEnd& end : crease_ends) {
    double& x = vertex_uv[end.vertex][end.root_axis];
    if (std::abs(x - std::round(x)) < 1e-2) x = std::round(x);
  }
  result.potentials.pole_free_axis.assign(vertices, -1);
  result.potentials.unknowns = std::size_t(unknowns);
  result.potentials.corner_uv.resize(faces);
  result.transitions.assign(faces, {});
  for (std::size_t t = 0; t < faces; ++t) {
    for (int k = 0; k < 3; ++k) {
      const CornerValue& value = corner[t][k];
      UV uv = rotate(vertex_uv[mesh.triangles[t][k]], value.turns);
      for (const Term& term : value.terms) {
        UV shift = rotate(translation[term.chain], term.turns);
        uv = {uv[0] + term.sign * shift[0], uv[1] + term.sign * shift[1]};
      }
      result.potentials.corner_uv[t][k] = uv;
      Crossing c = crossing(Index(t), k);
      if (c.chain >= 0) {
        Transition forward{c.rotation, translation[c.chain]};
        result.transitions[t][k] = c.from_left ? forward : forward.inverse();
      }
    }
    const auto& q = result.potentials.corner_uv[t];
    double area = (q[1][0] - q[0][0]) * (q[2][1] - q[0][1]) - (q[2][0] - q[0][0]) * (q[1][1] - q[0][1]);
    if (!(area > 0)) ++result.potentials.flipped_triangles;
  }
  return result;
}

}  // namespace varimesh::quadrangulate
