#include "quadrangulate/meta_system.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <numeric>
#include <optional>

#include "common/error.h"
#include "mesh/vector_math.h"
#include "quadrangulate/quadrangulate.h"

namespace varimesh::quadrangulate {
namespace {

constexpr const char* kGraphField = "params.graph";

UV direction(int tag) {
  switch (tag & 3) {
    case kPlusU: return {1, 0};
    case kPlusV: return {0, 1};
    case kMinusU: return {-1, 0};
    default: return {0, -1};
  }
}

std::string face_name(const MetaGraph& g, std::size_t f) {
  std::string edges;
  for (Index h : g.face_cycle[f]) edges += (edges.empty() ? "" : ", ") + std::to_string(g.half_edges[h].edge);
  return "meta-face " + std::to_string(f) + " (meta-edges " + edges + ")";
}

// Turns at each corner of a tagged face, in quarter turns: the change of
// direction from the previous half-edge; a reversal counts +2 at a sharp
// corner and -2 where the face wraps around its corner.
std::vector<int> turns_of(const MetaGraph& g, const std::vector<Index>& cycle) {
  std::vector<int> turns(cycle.size());
  for (std::size_t i = 0; i < cycle.size(); ++i) {
    const auto& previous = g.half_edges[cycle[(i + cycle.size() - 1) % cycle.size()]];
    const auto& h = g.half_edges[cycle[i]];
    int turn = ((h.tag - previous.tag) % 4 + 4) % 4;
    if (turn == 3) turn = -1;
    if (turn == 2 && h.corner_angle > std::numbers::pi) turn = -2;
    turns[i] = turn;
  }
  return turns;
}

void tag_face(MetaGraph& g, std::size_t f) {
  const auto& cycle = g.face_cycle[f];
  const std::size_t n = cycle.size();
  // Exterior angle of each corner in quarter turns, rounded, then the
  // cheapest changes until the turns make one full turn (4).
  std::vector<double> exact(n);
  std::vector<int> turns(n);
  int total = 0;
  for (std::size_t i = 0; i < n; ++i) {
    exact[i] = 2.0 * (std::numbers::pi - g.half_edges[cycle[i]].corner_angle) / std::numbers::pi;
    turns[i] = std::clamp(int(std::lround(exact[i])), -2, 2);
    total += turns[i];
  }
  while (total != 4) {
    const int step = total < 4 ? 1 : -1;
    std::size_t best = n;
    double best_cost = INFINITY;
    for (std::size_t i = 0; i < n; ++i) {
      int changed = turns[i] + step;
      if (changed < -2 || changed > 2) continue;
      double cost = std::abs(exact[i] - changed) - std::abs(exact[i] - turns[i]);
      if (cost < best_cost) best_cost = cost, best = i;
    }
    if (best == n)
      throw InputError("invalid_graph", face_name(g, f) + " cannot be made an orthogonal polygon: it needs more meta-edges",
                       at_field(kGraphField));
    turns[best] += step;
    total += step;
  }
  int tag = kPlusU;
  for (std::size_t i = 0; i < n; ++i) {
    if (i > 0) tag = ((tag + turns[i]) % 4 + 4) % 4;
    g.half_edges[cycle[i]].tag = tag;
  }
}

}  // namespace

UV rotate(const UV& p, int quarter_turns) {
  switch ((quarter_turns % 4 + 4) % 4) {
    case 0: return p;
    case 1: return {-p[1], p[0]};
    case 2: return {-p[0], -p[1]};
    default: return {p[1], -p[0]};
  }
}

const char* continuity_name(Continuity c) {
  switch (c) {
    case Continuity::Regular: return "regular";
    case Continuity::Reverse: return "reverse";
    case Continuity::Switch: return "switch";
    case Continuity::ReverseSwitch: return "reverse-switch";
    default: return "boundary";
  }
}

void assign_tags(MetaGraph& g) {
  for (std::size_t f = 0; f < g.face_cycle.size(); ++f) {
    const auto& cycle = g.face_cycle[f];
    std::size_t tagged = 0, sides = 0;
    for (Index h : cycle)
      if (!g.half_edges[h].pole_side) {
        ++sides;
        tagged += g.half_edges[h].tag >= 0;
      }
    if (tagged == 0) {
      tag_face(g, f);
      continue;
    }
    if (tagged < sides)
      throw InputError("invalid_graph", face_name(g, f) + " has " + std::to_string(tagged) + " of its " +
                                            std::to_string(sides) + " half-edges tagged: tag all or none",
                       at_field(kGraphField));
    // A pole's side turns left from the meta-edge that reaches the pole.
    for (std::size_t i = 0; i < cycle.size(); ++i)
      if (g.half_edges[cycle[i]].pole_side)
        g.half_edges[cycle[i]].tag = (g.half_edges[cycle[(i + cycle.size() - 1) % cycle.size()]].tag + 1) % 4;
    std::vector<int> turns = turns_of(g, cycle);
    int total = 0;
    for (int t : turns) total += t;
    if (total != 4)
      throw InputError("invalid_graph", face_name(g, f) + " is not an orthogonal polygon with these tags: its turns add up to " +
                                            std::to_string(90 * total) + " degrees instead of 360",
                       at_field(kGraphField));
  }
}

void tag_quad_patches(MetaGraph& g) {
  for (std::size_t f = 0; f < g.face_cycle.size(); ++f) {
    const auto& cycle = g.face_cycle[f];
    if (cycle.size() != 4)
      throw InputError("invalid_graph", face_name(g, f) + " has " + std::to_string(cycle.size()) + " sides, not 4",
                       at_field(kGraphField));
    for (std::size_t i = 0; i < 4; ++i) g.half_edges[cycle[i]].tag = int(i);
  }
}

MetaParameters solve_meta_system(const TriangleMesh& mesh, const MetaGraph& g, const SingularityGraphSpec& spec,
                                 double target_edge_length) {
  const std::size_t edges = g.edge_path.size(), faces = g.face_cycle.size();
  MetaParameters m;
  // Rows: per face, the u and v closure of its polygon.
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(Eigen::Index(2 * faces), Eigen::Index(edges));
  for (std::size_t f = 0; f < faces; ++f)
    for (Index h : g.face_cycle[f]) {
      UV d = direction(g.half_edges[h].tag);
      a(Eigen::Index(2 * f), g.half_edges[h].edge) += d[0];
      a(Eigen::Index(2 * f + 1), g.half_edges[h].edge) += d[1];
    }
  // Wanted lengths: the user's counts, else the path length in target edges.
  std::vector<double> wanted(edges);
  std::vector<bool> fixed(edges, false);
  auto path_length = [&](std::size_t e) {
    double length = 0;
    const auto& path = g.edge_path[e];
    for (std::size_t k = 0; k + 1 < path.size(); ++k) length += norm(sub(mesh.positions[path[k + 1]], mesh.positions[path[k]]));
    return length;
  };
  for (std::size_t e = 0; e < edges; ++e) {
    if (e >= spec.meta_edges.size()) {  // a pole's side
      Index pole = g.edge_ends[e][0];
      auto given = std::find_if(spec.pole_isolines.begin(), spec.pole_isolines.end(), [&](const auto& p) { return p.first == pole; });
      if (given != spec.pole_isolines.end()) {
        wanted[e] = given->second;
        fixed[e] = true;
      } else {
        std::size_t meridian = 0;
        while (g.edge_ends[meridian][0] != pole && g.edge_ends[meridian][1] != pole) ++meridian;
        wanted[e] = std::max(1.0, 2 * path_length(meridian) / target_edge_length);
      }
      continue;
    }
    if (spec.meta_edges[e].isolines) {
      wanted[e] = *spec.meta_edges[e].isolines;
      fixed[e] = true;
      continue;
    }
    wanted[e] = std::max(1.0, path_length(e) / target_edge_length);
  }
  // An edge length so short that one meta-edge alone passes the quad limit:
  // refused before the counts are rounded to integers (past 2^63, undefined).
  for (std::size_t e = 0; e < edges; ++e)
    if (!fixed[e] && !(wanted[e] <= double(kMaxQuads))) {
      char text[160];
      std::snprintf(text, sizeof text, "meta-edge %zu would need about %.2g isolines at a target edge length of %g; at most %zu quads",
                    e, wanted[e], target_edge_length, kMaxQuads);
      throw InputError("too_many_quads", text, at_field("params.target_edge_length"));
    }

  // Gauss-Jordan elimination, pivoting on edges without a user count first so
  // that those stay independent.
  std::vector<Eigen::Index> order(edges);
  std::iota(order.begin(), order.end(), 0);
  std::stable_partition(order.begin(), order.end(), [&](Eigen::Index e) { return !fixed[e]; });
  std::vector<Eigen::Index> pivot_of_row;
  std::vector<bool> dependent(edges, false);
  Eigen::Index row = 0;
  for (Eigen::Index col : order) {
    if (row == a.rows()) break;
    Eigen::Index best = row;
    for (Eigen::Index r = row; r < a.rows(); ++r)
      if (std::abs(a(r, col)) > std::abs(a(best, col))) best = r;
    if (std::abs(a(best, col)) < 1e-9) continue;
    a.row(row).swap(a.row(best));
    a.row(row) /= a(row, col);
    for (Eigen::Index r = 0; r < a.rows(); ++r)
      if (r != row && std::abs(a(r, col)) > 0) a.row(r) -= a(r, col) * a.row(row);
    pivot_of_row.push_back(col);
    dependent[col] = true;
    ++row;
  }
  std::vector<Eigen::Index> free_edges;
  for (std::size_t e = 0; e < edges; ++e)
    if (!dependent[e]) free_edges.push_back(Eigen::Index(e));
  m.independent_edges = int(free_edges.size());

  // D = N y over the free edges y; user-fixed free edges keep their count,
  // the others follow the wanted lengths in the least-squares sense.
  Eigen::MatrixXd n = Eigen::MatrixXd::Zero(Eigen::Index(edges), Eigen::Index(free_edges.size()));
  for (std::size_t j = 0; j < free_edges.size(); ++j) {
    n(free_edges[j], Eigen::Index(j)) = 1;
    for (std::size_t r = 0; r < pivot_of_row.size(); ++r) n(pivot_of_row[r], Eigen::Index(j)) = -a(Eigen::Index(r), free_edges[j]);
  }
  auto solve_for = [&](double scale) {
    std::vector<Eigen::Index> unknown;
    Eigen::VectorXd y = Eigen::VectorXd::Zero(Eigen::Index(free_edges.size()));
    for (std::size_t j = 0; j < free_edges.size(); ++j) {
      if (fixed[free_edges[j]]) y(Eigen::Index(j)) = wanted[free_edges[j]];
      else unknown.push_back(Eigen::Index(j));
    }
    if (!unknown.empty()) {
      // Minimise sum over all edges (D_e - wanted_e)^2, weighting user counts heavily.
      Eigen::MatrixXd lhs = Eigen::MatrixXd::Zero(Eigen::Index(edges), Eigen::Index(unknown.size()));
      Eigen::VectorXd rhs = Eigen::VectorXd::Zero(Eigen::Index(edges));
      for (std::size_t e = 0; e < edges; ++e) {
        double w = fixed[e] ? 1e3 : 1.0;
        double known = 0;
        for (std::size_t j = 0; j < free_edges.size(); ++j)
          if (fixed[free_edges[j]]) known += n(Eigen::Index(e), Eigen::Index(j)) * y(Eigen::Index(j));
        for (std::size_t u = 0; u < unknown.size(); ++u) lhs(Eigen::Index(e), Eigen::Index(u)) = w * n(Eigen::Index(e), unknown[u]);
        rhs(Eigen::Index(e)) = w * ((fixed[e] ? wanted[e] : scale * wanted[e]) - known);
      }
      Eigen::VectorXd x = lhs.colPivHouseholderQr().solve(rhs);
      for (std::size_t u = 0; u < unknown.size(); ++u) y(unknown[u]) = std::max(1.0, double(std::lround(x(Eigen::Index(u)))));
    }
    return Eigen::VectorXd(n * y);
  };
  std::optional<std::size_t> short_edge;
  Eigen::VectorXd d;
  for (double scale = 1; scale <= 16; scale *= 2) {
    d = solve_for(scale);
    short_edge.reset();
    for (std::size_t e = 0; e < edges && !short_edge; ++e)
      if (!(d(Eigen::Index(e)) > 0.5) || std::abs(d(Eigen::Index(e)) - std::round(d(Eigen::Index(e)))) > 1e-6) short_edge = e;
    if (!short_edge) break;
  }
  if (short_edge)
    throw InputError("invalid_graph", "the meta-system gives meta-edge " + std::to_string(*short_edge) + " a length of " +
                                          std::to_string(d(Eigen::Index(*short_edge))) +
                                          " quads: its tags or the isoline counts leave no valid tiling",
                     at_field(std::string(kGraphField) + ".meta_edges[" + std::to_string(*short_edge) + "]"));
  for (std::size_t e = 0; e < edges; ++e) {
    m.isolines.push_back(int(std::lround(d(Eigen::Index(e)))));
    if (fixed[e] && m.isolines[e] != int(wanted[e]))
      throw InputError("invalid_graph", "the isoline counts conflict: meta-edge " + std::to_string(e) + " asks for " +
                                            std::to_string(int(wanted[e])) + " but the other counts force " +
                                            std::to_string(m.isolines[e]),
                       at_field(std::string(kGraphField) + ".meta_edges[" + std::to_string(e) + "].isolines"));
  }

  // Corners: walk each face from (0, 0).
  m.corner.assign(g.half_edges.size(), {0, 0});
  std::vector<Index> next(g.half_edges.size(), -1);
  for (const auto& cycle : g.face_cycle) {
    UV at{0, 0};
    for (std::size_t i = 0; i < cycle.size(); ++i) {
      const auto& h = g.half_edges[cycle[i]];
      m.corner[cycle[i]] = at;
      UV dir = direction(h.tag);
      at = {at[0] + m.isolines[h.edge] * dir[0], at[1] + m.isolines[h.edge] * dir[1]};
      next[cycle[i]] = cycle[(i + 1) % cycle.size()];
    }
  }
  // Chart changes across each meta-edge (forward side -> backward side).
  m.rotation.assign(edges, 0);
  m.translation.assign(edges, {0, 0});
  m.continuity.assign(edges, Continuity::Boundary);
  for (std::size_t e = 0; e < edges; ++e) {
    const auto& h = g.half_edges[2 * e];
    const auto& twin = g.half_edges[2 * e + 1];
    if (h.twin < 0) continue;
    int r = ((twin.tag + 2 - h.tag) % 4 + 4) % 4;
    m.rotation[e] = r;
    m.continuity[e] = r == 0 ? Continuity::Regular : r == 2 ? Continuity::Reverse : r == 3 ? Continuity::Switch
                                                                                          : Continuity::ReverseSwitch;
    // The start vertex of the forward side is where the backward side ends.
    const UV& a_p = m.corner[2 * e];
    const UV& b_p = m.corner[next[2 * e + 1]];
    UV ra = rotate(a_p, r);
    m.translation[e] = {b_p[0] - ra[0], b_p[1] - ra[1]};
  }
  return m;
}

}  // namespace varimesh::quadrangulate
