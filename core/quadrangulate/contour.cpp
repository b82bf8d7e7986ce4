#include "quadrangulate/contour.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <unordered_map>
#include <unordered_set>

#include "mesh/vector_math.h"

namespace varimesh::quadrangulate {

Transition Transition::inverse() const {
  Transition i;
  i.rotation = (4 - rotation) % 4;
  UV r = rotate(translation, i.rotation);
  i.translation = {-r[0], -r[1]};
  return i;
}

EdgeTransitions meta_edge_transitions(const MetaGraph& g, const MetaParameters& m) {
  EdgeTransitions transitions(g.cut_half_edge.size());
  for (std::size_t t = 0; t < transitions.size(); ++t)
    for (int i = 0; i < 3; ++i) {
      Index h = g.cut_half_edge[t][i];
      if (h < 0) continue;
      Transition forward{m.rotation[h / 2], m.translation[h / 2]};
      transitions[t][i] = g.half_edges[h].forward ? forward : forward.inverse();
    }
  return transitions;
}

namespace {

// Isoline graph nodes, identified so that every triangle that sees a point
// names it the same way: an integer point inside a triangle; a mesh vertex
// (at most one integer line passes through it unless it is an integer
// point); a line crossing the inside of a mesh edge, or an integer point
// there, both in the chart of the lower-numbered triangle at the edge.
struct NodeKey {
  std::int64_t type, a, b, c, d;
  bool operator==(const NodeKey&) const = default;
};
struct NodeKeyHash {
  std::size_t operator()(const NodeKey& k) const {
    std::uint64_t h = 1469598103934665603ull;
    for (std::int64_t x : {k.type, k.a, k.b, k.c, k.d}) h = (h ^ std::uint64_t(x)) * 1099511628211ull;
    return std::size_t(h);
  }
};

struct Node {
  Point3 position;
  Vector3 normal{0, 0, 0};  // sum of the normals of the triangles that saw it
  bool integer_point = false;
  // Where it lies: inside `triangle` (face point), at mesh vertex `vertex`, or
  // on edge `edge` of `triangle` (the first triangle that named it).
  enum class Place { Face, Vertex, Edge } place = Place::Face;
  Index triangle = -1, vertex = -1;
  int edge = -1;
};

// The direction of an isoline segment leaving a node, in the chart of the
// triangle it crosses: one of (±1, 0), (0, ±1).
struct LinkDirection {
  Index triangle = -1;
  UV direction{0, 0};
};

// Exact tests throughout: vertex values near integers were snapped to them,
// so coincidences (an isoline through a vertex, two crossing on an edge) are
// exact, and every triangle classifies a point the same way. A tolerance
// here would let one isoline see an integer point on an edge that the other
// sees just inside the triangle.
bool is_integer(double x) { return x == std::round(x); }

class IsolineGraph {
 public:
  IsolineGraph(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const EdgeTransitions& transitions,
               const Potentials& potentials)
      : mesh_(mesh), adjacency_(adjacency), transitions_(transitions), uv_(potentials.corner_uv),
        pole_free_axis_(potentials.pole_free_axis) {}

  void cut_triangle(Index t) {
    const auto& q = uv_[t];
    const auto& tri = mesh_.triangles[t];
    normal_ = cross(sub(mesh_.positions[tri[1]], mesh_.positions[tri[0]]), sub(mesh_.positions[tri[2]], mesh_.positions[tri[0]]));
    double length = norm(normal_);
    if (!(length > 0)) return;
    normal_ = scale(normal_, 1 / length);
    for (int k = 0; k < 3; ++k)
      if (pole_free_axis_[tri[k]] >= 0) {
        cut_pole_triangle(t, k, pole_free_axis_[tri[k]]);
        return;
      }
    for (int axis = 0; axis < 2; ++axis) {
      const int other = 1 - axis;
      double lo = std::min({q[0][axis], q[1][axis], q[2][axis]}), hi = std::max({q[0][axis], q[1][axis], q[2][axis]});
      for (double c = std::ceil(lo); c <= hi; c += 1) cut_line(t, axis, other, c);
    }
  }

  std::vector<Node> nodes;
  std::unordered_set<std::uint64_t> links;  // node pairs, lower id in the high bits
  std::unordered_map<std::uint64_t, LinkDirection> directions;  // by directed_key(from, to)

  static std::uint64_t directed_key(Index from, Index to) {
    return (std::uint64_t(std::uint32_t(from)) << 32) | std::uint64_t(std::uint32_t(to));
  }

  // The angle, counter-clockwise around integer node g, of its segment to
  // `next`, read from the (u, v) charts of the triangles around g: exact
  // where a 3D tangent plane is not (at a crease, on slivers). Triangles are
  // taken counter-clockwise around g, and within each the angle from its first
  // edge at g. Unset when the charts cannot tell: a pole, a flipped chart.
  std::optional<double> parameter_angle(Index g, Index next) const {
    auto it = directions.find(directed_key(g, next));
    if (it == directions.end()) return std::nullopt;
    const Index t = it->second.triangle;
    const UV d = it->second.direction;
    const Node& n = nodes[g];
    auto angle_from = [&](const UV& ray) {
      return std::atan2(ray[0] * d[1] - ray[1] * d[0], ray[0] * d[0] + ray[1] * d[1]);
    };
    auto edge_ray = [&](Index triangle, int k) {  // along edge k of the triangle, in its chart
      const auto& q = uv_[triangle];
      return UV{q[(k + 1) % 3][0] - q[k][0], q[(k + 1) % 3][1] - q[k][1]};
    };
    constexpr double pi = std::numbers::pi;
    switch (n.place) {
      case Node::Place::Face:
        if (t != n.triangle) return std::nullopt;
        return std::atan2(d[1], d[0]);
      case Node::Place::Edge: {
        // The wedge of each triangle on the edge starts along its own copy of the edge.
        const Index first = n.triangle, second = adjacency_.neighbor[first][n.edge];
        int wedge = -1, k = -1;
        if (t == first) {
          wedge = 0;
          k = n.edge;
        } else if (t == second) {
          wedge = 1;
          k = local_edge(second, mesh_.triangles[first][(n.edge + 1) % 3], mesh_.triangles[first][n.edge]);
        }
        if (k < 0) return std::nullopt;
        double a = angle_from(edge_ray(t, k));
        if (a < 0 || a > pi) return std::nullopt;
        return wedge * pi + a;
      }
      case Node::Place::Vertex: {
        const Index v = n.vertex;
        if (pole_free_axis_[v] >= 0) return std::nullopt;
        auto corner_of = [&](Index triangle) {
          const auto& tri = mesh_.triangles[triangle];
          return tri[0] == v ? 0 : tri[1] == v ? 1 : 2;
        };
        // Back to the first triangle after a mesh boundary (any one on a closed fan).
        Index start = n.triangle;
        const std::size_t valence = std::size_t(adjacency_.vertex_start[v + 1] - adjacency_.vertex_start[v]);
        for (std::size_t step = 0; step < valence; ++step) {
          Index previous = adjacency_.neighbor[start][corner_of(start)];  // across the edge v -> next corner
          if (previous < 0 || previous == n.triangle) break;
          start = previous;
        }
        Index current = start;
        for (std::size_t position = 0; position < valence && current >= 0; ++position) {
          const int k = corner_of(current);
          if (current == t) {
            const UV ray = edge_ray(current, k), other = edge_ray(current, (k + 2) % 3);
            const double corner = std::atan2(ray[0] * -other[1] - ray[1] * -other[0], ray[0] * -other[0] + ray[1] * -other[1]);
            double a = angle_from(ray);
            if (!(corner > 0) || a < 0 || a > corner) return std::nullopt;
            return double(position) * 2 * pi + a;
          }
          current = adjacency_.neighbor[current][(k + 2) % 3];  // across the edge from the far corner back to v
          if (current == start) break;
        }
        return std::nullopt;
      }
    }
    return std::nullopt;
  }

  // True when the segment between nodes a and b runs along a mesh boundary
  // edge (both lie on one).
  bool along_boundary(Index a, Index b) const {
    auto edges_of = [&](const Node& n) {  // the boundary edges the node lies on, as (min, max) vertex pairs
      std::vector<std::pair<Index, Index>> edges;
      auto add_if_boundary = [&](Index t, int k) {
        if (adjacency_.neighbor[t][k] < 0)
          edges.push_back(std::minmax(mesh_.triangles[t][k], mesh_.triangles[t][(k + 1) % 3]));
      };
      if (n.place == Node::Place::Edge) add_if_boundary(n.triangle, n.edge);
      if (n.place == Node::Place::Vertex)
        for (Index i = adjacency_.vertex_start[n.vertex]; i < adjacency_.vertex_start[n.vertex + 1]; ++i) {
          Index t = adjacency_.vertex_faces[i];
          for (int k = 0; k < 3; ++k)
            if (mesh_.triangles[t][k] == n.vertex || mesh_.triangles[t][(k + 1) % 3] == n.vertex) add_if_boundary(t, k);
        }
      return edges;
    };
    const auto ea = edges_of(nodes[a]), eb = edges_of(nodes[b]);
    for (const auto& e : ea)
      if (std::find(eb.begin(), eb.end(), e) != eb.end()) return true;
    return false;
  }

 private:
  void cut_line(Index t, int axis, int other, double c) {
    const auto& q = uv_[t];
    double s[3];
    int zeros = 0;
    for (int k = 0; k < 3; ++k) {
      s[k] = q[k][axis] - c;
      zeros += s[k] == 0;
    }
    if (zeros == 3) return;  // a degenerate image
    std::vector<std::pair<double, Index>> points;  // (other coordinate, node)
    if (zeros == 2) {
      // The line runs along an edge: traced once, from the lower-numbered side.
      int k = s[0] != 0 ? 1 : s[1] != 0 ? 2 : 0;
      Index neighbour = adjacency_.neighbor[t][k];
      if (neighbour >= 0 && neighbour < t) return;
      int l = (k + 1) % 3;
      points.push_back({q[k][other], vertex_node(t, k)});
      points.push_back({q[l][other], vertex_node(t, l)});
      double a = std::min(q[k][other], q[l][other]), b = std::max(q[k][other], q[l][other]);
      for (double d = std::ceil(a); d <= b; d += 1) {
        if (d == a || d == b) continue;
        double lambda = (d - q[k][other]) / (q[l][other] - q[k][other]);
        UV p = axis == 0 ? UV{c, d} : UV{d, c};
        points.push_back({d, edge_node(t, k, lambda, axis, c, true, p)});
      }
    } else {
      for (int k = 0; k < 3; ++k) {
        if (s[k] == 0) points.push_back({q[k][other], vertex_node(t, k)});
        int l = (k + 1) % 3;
        if ((s[k] < 0 && s[l] > 0) || (s[k] > 0 && s[l] < 0)) {
          double lambda = s[k] / (s[k] - s[l]);
          double y = q[k][other] + lambda * (q[l][other] - q[k][other]);
          // An integer point here, by the one test every triangle and both
          // isolines through it share (its side of this edge).
          UV p = axis == 0 ? UV{c, std::round(y)} : UV{std::round(y), c};
          bool grid = edge_side(t, k, p) == 0;
          points.push_back({y, edge_node(t, k, lambda, axis, c, grid, p)});
        }
      }
      if (points.size() < 2) return;  // the line only touches a corner
      std::sort(points.begin(), points.end());
      // The integer points strictly inside t on this line lie between the
      // two ends, whatever rounding says about their coordinate.
      std::vector<std::pair<double, Index>> inner;
      double a = points.front().first, b = points.back().first;
      for (double d = std::floor(a) - 1; d <= std::ceil(b) + 1; d += 1) {
        UV p = axis == 0 ? UV{c, d} : UV{d, c};
        if (strictly_inside(t, p)) inner.push_back({d, face_node(t, p)});
      }
      std::sort(inner.begin(), inner.end());
      std::vector<Index> chain{points.front().second};
      for (const auto& [d, n] : inner) chain.push_back(n);
      chain.push_back(points.back().second);
      for (std::size_t i = 0; i + 1 < chain.size(); ++i) link(chain[i], chain[i + 1], t, unit(other, 1));
      return;
    }
    std::sort(points.begin(), points.end());
    for (std::size_t i = 0; i + 1 < points.size(); ++i) link(points[i].second, points[i + 1].second, t, unit(other, 1));
  }

  static UV unit(int axis, double sign) { return axis == 0 ? UV{sign, 0} : UV{0, sign}; }

  // The local index of the edge a -> b in triangle t, or -1.
  int local_edge(Index t, Index a, Index b) const {
    if (t < 0) return -1;
    const auto& tri = mesh_.triangles[t];
    for (int k = 0; k < 3; ++k)
      if (tri[k] == a && tri[(k + 1) % 3] == b) return k;
    return -1;
  }

  // Which side of t's edge k the point p (in t's chart) lies on: +1 inside,
  // 0 on the line, -1 outside. Computed in the chart of the lower-numbered
  // triangle at the edge, with the edge's ends in vertex order, so t and its
  // neighbour evaluate the very same expression and always agree.
  int edge_side(Index t, int k, UV p) const {
    const auto& tri = mesh_.triangles[t];
    Index chart = t;
    Index neighbour = adjacency_.neighbor[t][k];
    if (neighbour >= 0 && neighbour < t) {
      p = transitions_[t][k].apply(p);
      chart = neighbour;
    }
    Index a = std::min(tri[k], tri[(k + 1) % 3]), b = std::max(tri[k], tri[(k + 1) % 3]);
    const auto& ct = mesh_.triangles[chart];
    const auto& cq = uv_[chart];
    int ia = ct[0] == a ? 0 : ct[1] == a ? 1 : 2, ib = ct[0] == b ? 0 : ct[1] == b ? 1 : 2;
    const UV &qa = cq[ia], &qb = cq[ib];
    double orient = (qb[0] - qa[0]) * (p[1] - qa[1]) - (qb[1] - qa[1]) * (p[0] - qa[0]);
    int sign = orient > 0 ? 1 : orient < 0 ? -1 : 0;
    return tri[k] == a ? sign : -sign;  // t's edge runs a -> b or b -> a
  }

  bool strictly_inside(Index t, const UV& p) const {
    for (int k = 0; k < 3; ++k)
      if (edge_side(t, k, p) <= 0) return false;
    return true;
  }

  // A triangle at a pole P (corner k): in the (u, v) plane it is the
  // trapezoid between its far edge ab and P's side, the segment where the
  // fixed coordinate is that of P. The edges aP and bP keep the free
  // coordinate of a and b; the isolines of the free coordinate all run into P.
  void cut_pole_triangle(Index t, int k, int free) {
    const auto& q = uv_[t];
    const int fixed = 1 - free, a = (k + 1) % 3, b = (k + 2) % 3;
    const double pole = q[k][fixed], ua = q[a][fixed], ub = q[b][fixed], ya = q[a][free], yb = q[b][free];
    if (ua == pole || ub == pole) return;  // a degenerate trapezoid
    const Index pole_node = vertex_node(t, k, true);
    const Point3& p = mesh_.positions[mesh_.triangles[t][k]];
    auto uv_of = [&](double along_fixed, double along_free) {
      UV x;
      x[fixed] = along_fixed;
      x[free] = along_free;
      return x;
    };
    // The point (c, d) of the trapezoid, inside it: on the segment from the
    // point of ab where the free coordinate is d to P.
    auto inside = [&](double c, double d) {
      double lambda = (d - ya) / (yb - ya), at = ua + lambda * (ub - ua);
      const auto& tri = mesh_.triangles[t];
      Point3 x = add(mesh_.positions[tri[a]], scale(sub(mesh_.positions[tri[b]], mesh_.positions[tri[a]]), lambda));
      return add(x, scale(sub(p, x), (c - at) / (pole - at)));
    };
    // Isolines of the free coordinate: from ab (or a or b) into P.
    if (ya != yb)
      for (double d = std::ceil(std::min(ya, yb)); d <= std::max(ya, yb); d += 1) {
        std::vector<Index> chain;
        double start;
        if (d == ya || d == yb) {  // along the edge aP or bP
          const int corner = d == ya ? a : b;
          const int edge = corner == a ? k : b;  // local edge P -> a is k, b -> P is b
          start = q[corner][fixed];
          chain.push_back(vertex_node(t, corner));
          for (double c : integers_between(start, pole, pole)) {
            double lambda = (c - q[edge][fixed]) / (q[(edge + 1) % 3][fixed] - q[edge][fixed]);
            chain.push_back(edge_node(t, edge, lambda, fixed, c, true, uv_of(c, d)));
          }
        } else {
          double lambda = (d - ya) / (yb - ya);
          start = ua + lambda * (ub - ua);
          chain.push_back(edge_node(t, a, lambda, free, d, is_integer(start), uv_of(std::round(start), d)));
          for (double c : integers_between(start, pole, pole)) chain.push_back(face_node_at(t, uv_of(c, d), inside(c, d)));
        }
        chain.push_back(pole_node);
        for (std::size_t i = 0; i + 1 < chain.size(); ++i) link(chain[i], chain[i + 1], t, unit(fixed, pole > start ? 1 : -1));
      }
    // Isolines of the fixed coordinate: across the trapezoid, short of P.
    for (double c = std::ceil(std::min({ua, ub, pole})); c <= std::max({ua, ub, pole}); c += 1) {
      if (c == pole) continue;
      std::vector<std::pair<double, Index>> points;  // (free coordinate, node)
      auto cross_pole_edge = [&](int corner, int edge, double y) {
        double u_corner = q[corner][fixed];
        if (u_corner == c) {
          points.push_back({y, vertex_node(t, corner)});
        } else if ((u_corner - c) * (pole - c) < 0) {
          double lambda = (c - q[edge][fixed]) / (q[(edge + 1) % 3][fixed] - q[edge][fixed]);
          points.push_back({y, edge_node(t, edge, lambda, fixed, c, y == std::round(y), uv_of(c, y))});
        }
      };
      cross_pole_edge(a, k, ya);
      cross_pole_edge(b, b, yb);
      if ((ua - c) * (ub - c) < 0) {
        double lambda = (c - ua) / (ub - ua), y = ya + lambda * (yb - ya);
        points.push_back({y, edge_node(t, a, lambda, fixed, c, is_integer(y), uv_of(c, std::round(y)))});
      }
      if (points.size() < 2) continue;
      std::sort(points.begin(), points.end());
      double lo = points.front().first, hi = points.back().first;
      for (double d : integers_between(lo, hi)) points.push_back({d, face_node_at(t, uv_of(c, d), inside(c, d))});
      std::sort(points.begin(), points.end());
      for (std::size_t i = 0; i + 1 < points.size(); ++i) link(points[i].second, points[i + 1].second, t, unit(free, 1));
    }
  }

  // The integers strictly between a and b, ascending; or, when `towards` is
  // given, ordered from a towards it (a chain from a to the pole).
  static std::vector<double> integers_between(double a, double b, std::optional<double> towards = std::nullopt) {
    std::vector<double> values;
    for (double d = std::ceil(std::min(a, b)); d < std::max(a, b); d += 1)
      if (d > std::min(a, b)) values.push_back(d);
    if (towards && *towards < a) std::reverse(values.begin(), values.end());
    return values;
  }

  // A segment from a to b inside triangle t (or along its edge), running
  // along `direction` in t's chart.
  void link(Index a, Index b, Index t, UV direction) {
    if (a == b) return;
    auto lo = std::uint64_t(std::min(a, b)), hi = std::uint64_t(std::max(a, b));
    links.insert((lo << 32) | hi);
    directions.try_emplace(directed_key(a, b), LinkDirection{t, direction});
    directions.try_emplace(directed_key(b, a), LinkDirection{t, {-direction[0], -direction[1]}});
  }

  Index node(const NodeKey& key, const Point3& position, bool integer_point, Node::Place place, Index t, int edge = -1,
             Index vertex = -1) {
    auto [it, fresh] = index_.emplace(key, Index(nodes.size()));
    if (fresh) nodes.push_back({position, {0, 0, 0}, integer_point, place, t, vertex, edge});
    Node& n = nodes[it->second];
    n.normal = add(n.normal, normal_);
    return it->second;
  }

  Index vertex_node(Index t, int k, bool integer_point = false) {
    const UV& p = uv_[t][k];
    Index v = mesh_.triangles[t][k];
    return node({1, v, 0, 0, 0}, mesh_.positions[v], integer_point || (p[0] == std::round(p[0]) && p[1] == std::round(p[1])),
                Node::Place::Vertex, t, -1, v);
  }

  // A point on the inside of edge k of t, `lambda` of the way along it: on
  // the line x[axis] = c, and at the integer point p when `grid`.
  Index edge_node(Index t, int k, double lambda, int axis, double c, bool grid, UV p) {
    const auto& tri = mesh_.triangles[t];
    Index a = tri[k], b = tri[(k + 1) % 3];
    Index neighbour = adjacency_.neighbor[t][k];
    if (neighbour >= 0 && neighbour < t) {  // name it in the neighbour's chart
      Transition change = transitions_[t][k];
      if (grid) {
        p = change.apply(p);
      } else {
        UV on_line = axis == 0 ? UV{c, 0} : UV{0, c};
        axis = (axis + change.rotation) % 2;
        c = change.apply(on_line)[axis];
      }
    }
    Point3 position = add(mesh_.positions[a], scale(sub(mesh_.positions[b], mesh_.positions[a]), lambda));
    NodeKey key = grid ? NodeKey{3, std::min(a, b), std::max(a, b), std::llround(p[0]), std::llround(p[1])}
                       : NodeKey{2, std::min(a, b), std::max(a, b), axis, std::llround(c)};
    return node(key, position, grid, Node::Place::Edge, t, k);
  }

  Index face_node_at(Index t, const UV& p, const Point3& position) {
    return node({0, t, std::llround(p[0]), std::llround(p[1]), 0}, position, true, Node::Place::Face, t);
  }

  Index face_node(Index t, const UV& p) {
    const auto& q = uv_[t];
    const auto& tri = mesh_.triangles[t];
    double e1u = q[1][0] - q[0][0], e1v = q[1][1] - q[0][1], e2u = q[2][0] - q[0][0], e2v = q[2][1] - q[0][1];
    double det = e1u * e2v - e2u * e1v;
    double pu = p[0] - q[0][0], pv = p[1] - q[0][1];
    double l1 = (pu * e2v - e2u * pv) / det, l2 = (e1u * pv - pu * e1v) / det;
    Point3 position = add(add(scale(mesh_.positions[tri[0]], 1 - l1 - l2), scale(mesh_.positions[tri[1]], l1)),
                          scale(mesh_.positions[tri[2]], l2));
    return node({0, t, std::llround(p[0]), std::llround(p[1]), 0}, position, true, Node::Place::Face, t);
  }

  const TriangleMesh& mesh_;
  const TriangleAdjacency& adjacency_;
  const EdgeTransitions& transitions_;
  const std::vector<std::array<UV, 3>>& uv_;
  const std::vector<int>& pole_free_axis_;
  std::unordered_map<NodeKey, Index, NodeKeyHash> index_;
  Vector3 normal_{0, 0, 0};
};

// A chain of isoline segments from one integer point to the next.
struct Chain {
  Index start = -1, end = -1, first = -1, last = -1;  // first/last: the nodes after start and before end
  double angle = 0;                                   // direction at the start, counter-clockwise
  Index twin = -1;
  bool along_boundary = false;                        // every segment on a mesh boundary edge
};

}  // namespace

Contouring contour_integer_isolines(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                                    const EdgeTransitions& transitions, const Potentials& potentials) {
  IsolineGraph isolines(mesh, adjacency, transitions, potentials);
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) isolines.cut_triangle(Index(t));
  const auto& nodes = isolines.nodes;
  std::vector<std::vector<Index>> around(nodes.size());
  for (std::uint64_t link : isolines.links) {
    Index a = Index(link >> 32), b = Index(link & 0xffffffffu);
    around[a].push_back(b);
    around[b].push_back(a);
  }

  Contouring result;
  // Chains, from every integer point along each of its links.
  std::vector<Chain> chains;
  std::unordered_map<std::uint64_t, Index> chain_of;  // (start, first) -> chain
  auto pair_key = [](Index a, Index b) { return (std::uint64_t(a) << 32) | std::uint64_t(std::uint32_t(b)); };
  std::vector<std::vector<Index>> outgoing(nodes.size());
  std::vector<char> chart_ordered(nodes.size(), 0);
  bool open_surface = false;
  for (const auto& n : adjacency.neighbor)
    for (Index u : n) open_surface = open_surface || u < 0;
  for (std::size_t g = 0; g < nodes.size(); ++g) {
    if (!nodes[g].integer_point) continue;
    Vector3 n = nodes[g].normal;
    double length = norm(n);
    n = length > 0 ? scale(n, 1 / length) : Vector3{0, 0, 1};
    Vector3 e1 = std::abs(n[0]) < 0.9 ? cross(n, Vector3{1, 0, 0}) : cross(n, Vector3{0, 1, 0});
    e1 = scale(e1, 1 / norm(e1));
    Vector3 e2 = cross(n, e1);
    for (Index first : around[g]) {
      std::vector<Index> path{Index(g), first};
      bool broken = false;
      while (!nodes[path.back()].integer_point) {
        const auto& next = around[path.back()];
        if (next.size() != 2 || path.size() > nodes.size()) {
          broken = true;
          break;
        }
        path.push_back(next[0] == path[path.size() - 2] ? next[1] : next[0]);
      }
      if (broken) {
        ++result.broken_chains;
        continue;
      }
      // The direction towards a point a third of the way along, which is
      // steadier than the first (possibly tiny) segment.
      const Point3& origin = nodes[g].position;
      double reach = norm(sub(nodes[path.back()].position, origin));
      Index toward = path.back();
      for (std::size_t i = 1; i < path.size(); ++i)
        if (norm(sub(nodes[path[i]].position, origin)) >= reach / 3 && path[i] != Index(g)) {
          toward = path[i];
          break;
        }
      Vector3 d = sub(nodes[toward].position, origin);
      Chain c{Index(g), path.back(), first, path[path.size() - 2], std::atan2(dot(d, e2), dot(d, e1)), -1, open_surface};
      for (std::size_t i = 0; c.along_boundary && i + 1 < path.size(); ++i)
        c.along_boundary = isolines.along_boundary(path[i], path[i + 1]);
      chain_of[pair_key(c.start, c.first)] = Index(chains.size());
      outgoing[g].push_back(Index(chains.size()));
      chains.push_back(c);
    }
    // The charts' order when they all tell it (distinct angles), else the
    // tangent plane's.
    std::vector<double> chart_angles;
    for (Index c : outgoing[g])
      if (auto angle = isolines.parameter_angle(Index(g), chains[c].first)) chart_angles.push_back(*angle);
    std::vector<double> sorted = chart_angles;
    std::sort(sorted.begin(), sorted.end());
    if (chart_angles.size() == outgoing[g].size() && std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end()) {
      for (std::size_t i = 0; i < chart_angles.size(); ++i) chains[outgoing[g][i]].angle = chart_angles[i];
      chart_ordered[g] = 1;
      ++result.chart_ordered_points;
    }
    std::sort(outgoing[g].begin(), outgoing[g].end(), [&](Index a, Index b) { return chains[a].angle < chains[b].angle; });
  }
  for (auto& c : chains) {
    auto it = chain_of.find(pair_key(c.end, c.last));
    if (it != chain_of.end()) c.twin = it->second;
  }

  // Faces: from each chain, turn to the clockwise next chain at its end
  // (the face lies on the left). On a surface with boundaries the traced
  // faces include each boundary loop, seen from outside. The area test
  // below drops those of a flat border; a loop around a tube (a cylinder's
  // rim) is planar across the normals, so the sign of its area is noise,
  // but it does not turn in the surface (it is nearly geodesic) where a face
  // turns by a full circle: that tells them apart.
  auto turning = [&](const std::vector<Index>& face) {
    double total = 0;
    const std::size_t n = face.size();
    for (std::size_t i = 0; i < n; ++i) {
      const Point3& p = nodes[face[i]].position;
      const Vector3 in = sub(p, nodes[face[(i + n - 1) % n]].position), out = sub(nodes[face[(i + 1) % n]].position, p);
      const Vector3 normal = normalized(nodes[face[i]].normal, {0, 0, 0});
      total += std::atan2(dot(cross(in, out), normal), dot(in, out));
    }
    return total;
  };
  std::vector<Index> output_index(nodes.size(), -1);
  std::vector<char> used(chains.size(), 0);
  for (std::size_t c0 = 0; c0 < chains.size(); ++c0) {
    if (used[c0] || chains[c0].twin < 0) continue;
    std::vector<Index> face;
    bool closed = false, all_chart_ordered = true, all_along_boundary = true;
    for (Index c = Index(c0); c >= 0 && !used[c];) {
      used[c] = 1;
      face.push_back(chains[c].start);
      all_chart_ordered = all_chart_ordered && chart_ordered[chains[c].start];
      all_along_boundary = all_along_boundary && chains[c].along_boundary;
      Index twin = chains[c].twin;
      if (twin < 0) break;
      const auto& out = outgoing[chains[c].end];
      auto at = std::find(out.begin(), out.end(), twin) - out.begin();
      c = out[(std::size_t(at) + out.size() - 1) % out.size()];
      if (c == Index(c0)) closed = true;
    }
    if (!closed || face.size() < 3) {
      ++result.dropped_faces;
      continue;
    }
    // Faces traced the wrong way round lie outside a mesh boundary. Where
    // the charts ordered every corner the tracing is exact, and only a loop
    // all along the boundary is one; elsewhere the 3D shape has to tell.
    bool outside = all_along_boundary && open_surface;
    if (!all_chart_ordered && !outside) {
      Vector3 area{0, 0, 0}, normal{0, 0, 0};
      for (std::size_t i = 0; i < face.size(); ++i) {
        area = add(area, cross(nodes[face[i]].position, nodes[face[(i + 1) % face.size()]].position));
        normal = add(normal, nodes[face[i]].normal);
      }
      outside = !(dot(area, normal) > 0) || (open_surface && !(turning(face) > std::numbers::pi));
    }
    if (outside) {
      ++result.dropped_faces;
      continue;
    }
    std::vector<Index> polygon;
    for (Index n : face) {
      if (output_index[n] < 0) {
        output_index[n] = Index(result.mesh.positions.size());
        result.mesh.positions.push_back(nodes[n].position);
      }
      polygon.push_back(output_index[n]);
    }
    result.mesh.add_face(polygon.data(), polygon.size());
  }
  return result;
}

}  // namespace varimesh::quadrangulate
