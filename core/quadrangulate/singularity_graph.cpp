#include "quadrangulate/singularity_graph.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <numeric>
#include <string>
#include <unordered_map>

#include "common/error.h"
#include "mesh/vector_math.h"
#include "quadrangulate/vertex_paths.h"

namespace varimesh::quadrangulate {
namespace {

constexpr const char* kGraphField = "params.graph";

std::string edge_field(std::size_t e) { return std::string(kGraphField) + ".meta_edges[" + std::to_string(e) + "]"; }

std::uint64_t edge_key(Index a, Index b) {
  auto lo = std::uint64_t(std::min(a, b)), hi = std::uint64_t(std::max(a, b));
  return (lo << 32) | hi;
}

struct UnionFind {
  std::vector<Index> parent;
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  Index find(Index x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(Index a, Index b) { parent[find(a)] = find(b); }
};

void check_ids(const TriangleMesh& mesh, const SingularityGraphSpec& spec) {
  const std::string field = kGraphField;
  if (spec.meta_vertices.empty())
    throw InputError("invalid_graph", "the singularity graph has no meta-vertices", at_field(field + ".meta_vertices"));
  if (spec.meta_edges.empty())
    throw InputError("invalid_graph", "the singularity graph has no meta-edges", at_field(field + ".meta_edges"));
  std::unordered_map<Index, std::size_t> seen;
  for (std::size_t i = 0; i < spec.meta_vertices.size(); ++i) {
    Index v = spec.meta_vertices[i];
    std::string at = field + ".meta_vertices[" + std::to_string(i) + "]";
    if (v < 0 || std::size_t(v) >= mesh.positions.size())
      throw InputError("invalid_graph", "meta-vertex " + std::to_string(i) + " is mesh vertex " + std::to_string(v) +
                                            ", out of range [0, " + std::to_string(mesh.positions.size()) + ")",
                       at_field(at));
    if (auto [it, fresh] = seen.emplace(v, i); !fresh)
      throw InputError("invalid_graph", "meta-vertices " + std::to_string(it->second) + " and " + std::to_string(i) +
                                            " are the same mesh vertex " + std::to_string(v),
                       at_field(at));
  }
  for (std::size_t e = 0; e < spec.meta_edges.size(); ++e) {
    const auto& m = spec.meta_edges[e];
    for (Index end : {m.from, m.to})
      if (end < 0 || std::size_t(end) >= spec.meta_vertices.size())
        throw InputError("invalid_graph", "meta-edge " + std::to_string(e) + " names meta-vertex " + std::to_string(end) +
                                              ", out of range [0, " + std::to_string(spec.meta_vertices.size()) + ")",
                         at_field(edge_field(e)));
    for (const auto& tag : {m.tag_forward, m.tag_backward})
      if (tag && (*tag < 0 || *tag > 3))
        throw InputError("invalid_graph", "meta-edge " + std::to_string(e) + " has a tag outside u, v, -u, -v",
                         at_field(edge_field(e)));
    if (m.isolines && *m.isolines < 1)
      throw InputError("invalid_graph", "meta-edge " + std::to_string(e) + " asks for " + std::to_string(*m.isolines) +
                                            " isolines; it needs at least 1",
                       at_field(edge_field(e) + ".isolines"));
  }
}

// Paths of all meta-edges: the given ones checked, the others the shortest
// edge paths through vertices no other meta-edge uses. `owner[v]` is the
// meta-edge whose path runs through v (-2 for meta-vertices).
std::vector<std::vector<Index>> meta_edge_paths(const TriangleMesh& mesh, const SingularityGraphSpec& spec,
                                                const std::vector<std::vector<Index>>& around) {
  const std::size_t n = mesh.positions.size();
  std::vector<Index> owner(n, -1);
  for (Index v : spec.meta_vertices) owner[v] = -2;
  std::unordered_map<std::uint64_t, std::size_t> used_edges;
  std::vector<std::vector<Index>> paths(spec.meta_edges.size());

  auto claim = [&](std::size_t e, const std::vector<Index>& path) {
    for (std::size_t k = 0; k + 1 < path.size(); ++k) {
      if (auto [it, fresh] = used_edges.emplace(edge_key(path[k], path[k + 1]), e); !fresh)
        throw InputError("invalid_graph", "meta-edges " + std::to_string(it->second) + " and " + std::to_string(e) +
                                              " share the mesh edge (" + std::to_string(path[k]) + ", " +
                                              std::to_string(path[k + 1]) + ")",
                         at_field(edge_field(e)));
      if (k > 0) owner[path[k]] = Index(e);
    }
  };

  for (std::size_t e = 0; e < spec.meta_edges.size(); ++e) {
    const auto& m = spec.meta_edges[e];
    if (m.path.empty()) continue;
    const auto& p = m.path;
    const std::string at = edge_field(e) + ".path";
    Index from = spec.meta_vertices[m.from], to = spec.meta_vertices[m.to];
    if (p.size() < 2 || p.front() != from || p.back() != to)
      throw InputError("invalid_graph", "the path of meta-edge " + std::to_string(e) + " must run from mesh vertex " +
                                            std::to_string(from) + " to " + std::to_string(to),
                       at_field(at));
    if (m.from == m.to && p.size() < 4)
      throw InputError("invalid_graph", "meta-edge " + std::to_string(e) + " is a loop of fewer than 3 edges",
                       at_field(at));
    for (std::size_t k = 0; k < p.size(); ++k) {
      if (p[k] < 0 || std::size_t(p[k]) >= n)
        throw InputError("invalid_graph", "the path of meta-edge " + std::to_string(e) + " names mesh vertex " +
                                              std::to_string(p[k]) + ", out of range",
                         at_field(at + "[" + std::to_string(k) + "]"));
      if (k + 1 < p.size() && !std::binary_search(around[p[k]].begin(), around[p[k]].end(), p[k + 1]))
        throw InputError("invalid_graph", "the path of meta-edge " + std::to_string(e) + " jumps from vertex " +
                                              std::to_string(p[k]) + " to " + std::to_string(p[k + 1]) +
                                              ", which share no mesh edge",
                         at_field(at + "[" + std::to_string(k + 1) + "]"));
      if (k == 0 || k + 1 == p.size()) continue;
      if (owner[p[k]] == -2)
        throw InputError("invalid_graph", "meta-edge " + std::to_string(e) + " passes through a meta-vertex (mesh vertex " +
                                              std::to_string(p[k]) + "); split it there",
                         at_field(at + "[" + std::to_string(k) + "]"));
      if (owner[p[k]] >= 0)
        throw InputError("invalid_graph", "meta-edges " + std::to_string(owner[p[k]]) + " and " + std::to_string(e) +
                                              " cross at mesh vertex " + std::to_string(p[k]),
                         at_field(at + "[" + std::to_string(k) + "]"));
    }
    claim(e, p);
    paths[e] = p;
  }

  // Dijkstra through free vertices, in the order given.
  ShortestPaths search(mesh, around);
  for (std::size_t e = 0; e < spec.meta_edges.size(); ++e) {
    const auto& m = spec.meta_edges[e];
    if (!m.path.empty()) continue;
    if (m.from == m.to)
      throw InputError("invalid_graph", "meta-edge " + std::to_string(e) + " is a loop: give its path",
                       at_field(edge_field(e) + ".path"));
    Index source = spec.meta_vertices[m.from], target = spec.meta_vertices[m.to];
    // Other paths and meta-vertices are walls; so are edges other meta-edges use.
    search.search({source}, [&](Index v, Index w) {
      return (w == target || owner[w] == -1) && !used_edges.count(edge_key(v, w));
    }, target);
    if (!search.reached(target))
      throw InputError("invalid_graph", "meta-edge " + std::to_string(e) + " finds no path from mesh vertex " +
                                            std::to_string(source) + " to " + std::to_string(target) +
                                            " that avoids the other meta-edges",
                       at_field(edge_field(e)));
    std::vector<Index> path = search.path_to(target);
    claim(e, path);
    paths[e] = std::move(path);
  }
  return paths;
}

double corner_angle(const TriangleMesh& mesh, Index t, int k) {
  const auto& tri = mesh.triangles[t];
  const Point3& p = mesh.positions[tri[k]];
  Vector3 a = sub(mesh.positions[tri[(k + 1) % 3]], p), b = sub(mesh.positions[tri[(k + 2) % 3]], p);
  return std::atan2(norm(cross(a, b)), dot(a, b));
}

}  // namespace

MetaGraph build_meta_graph(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                           const SingularityGraphSpec& spec, bool poles) {
  check_ids(mesh, spec);
  const auto around = vertex_neighbours(mesh);
  MetaGraph g;
  g.meta_vertex = spec.meta_vertices;
  g.edge_path = meta_edge_paths(mesh, spec, around);
  for (const auto& m : spec.meta_edges) g.edge_ends.push_back({m.from, m.to});
  const std::size_t edges = g.edge_path.size(), triangles = mesh.triangles.size();

  // Mesh edge -> (meta-edge, position along its path).
  std::unordered_map<std::uint64_t, std::pair<Index, Index>> on_path;
  for (std::size_t e = 0; e < edges; ++e)
    for (std::size_t k = 0; k + 1 < g.edge_path[e].size(); ++k)
      on_path[edge_key(g.edge_path[e][k], g.edge_path[e][k + 1])] = {Index(e), Index(k)};

  // Triangle edges on a meta-edge, and which side they see.
  g.cut_half_edge.assign(triangles, {-1, -1, -1});
  std::vector<std::array<int, 2>> sides_seen(edges, {0, 0});
  for (std::size_t t = 0; t < triangles; ++t)
    for (int i = 0; i < 3; ++i) {
      Index a = mesh.triangles[t][i], b = mesh.triangles[t][(i + 1) % 3];
      auto it = on_path.find(edge_key(a, b));
      if (it == on_path.end()) {
        if (adjacency.neighbor[t][i] < 0)
          throw InputError("invalid_graph", "the mesh boundary edge (" + std::to_string(a) + ", " + std::to_string(b) +
                                                ") lies on no meta-edge: boundaries must be covered by the graph",
                           at_field(std::string(kGraphField) + ".meta_edges"));
        continue;
      }
      auto [e, k] = it->second;
      bool forward = g.edge_path[e][k] == a;
      g.cut_half_edge[t][i] = 2 * e + (forward ? 0 : 1);
      ++sides_seen[e][forward ? 0 : 1];
    }
  g.half_edges.resize(2 * edges);
  for (std::size_t e = 0; e < edges; ++e) {
    const Index segments = Index(g.edge_path[e].size()) - 1;
    for (int side = 0; side < 2; ++side) {
      auto& h = g.half_edges[2 * e + side];
      h.edge = Index(e);
      h.forward = side == 0;
      h.tag = side == 0 ? spec.meta_edges[e].tag_forward.value_or(-1) : spec.meta_edges[e].tag_backward.value_or(-1);
      if (sides_seen[e][side] != 0 && sides_seen[e][side] != segments)
        throw InputError("invalid_graph", "meta-edge " + std::to_string(e) + " runs partly along the mesh boundary",
                         at_field(edge_field(e)));
      if (sides_seen[e][side] == 0) h.face = -2;  // no side there: the mesh boundary
    }
    if (sides_seen[e][0] == 0 && sides_seen[e][1] == 0)
      throw InputError("invalid_graph", "meta-edge " + std::to_string(e) + " has no triangle on either side",
                       at_field(edge_field(e)));
  }
  for (std::size_t e = 0; e < edges; ++e)
    if (g.half_edges[2 * e].face != -2 && g.half_edges[2 * e + 1].face != -2) {
      g.half_edges[2 * e].twin = Index(2 * e + 1);
      g.half_edges[2 * e + 1].twin = Index(2 * e);
    }

  // Wedges: corners joined across the uncut edges at their vertex.
  UnionFind corners(3 * triangles);
  for (std::size_t t = 0; t < triangles; ++t)
    for (int i = 0; i < 3; ++i) {
      Index u = adjacency.neighbor[t][i];
      if (u < 0 || g.cut_half_edge[t][i] >= 0) continue;
      Index a = mesh.triangles[t][i], b = mesh.triangles[t][(i + 1) % 3];
      for (int j = 0; j < 3; ++j) {
        if (mesh.triangles[u][j] == a) corners.unite(Index(3 * t + i), Index(3 * u + j));
        if (mesh.triangles[u][j] == b) corners.unite(Index(3 * t + (i + 1) % 3), Index(3 * u + j));
      }
    }
  g.corner_wedge.resize(triangles);
  std::vector<Index> wedge_of_root(3 * triangles, -1);
  for (std::size_t t = 0; t < triangles; ++t)
    for (int k = 0; k < 3; ++k) {
      Index root = corners.find(Index(3 * t + k));
      if (wedge_of_root[root] < 0) {
        wedge_of_root[root] = Index(g.wedge_vertex.size());
        g.wedge_vertex.push_back(mesh.triangles[t][k]);
      }
      g.corner_wedge[t][k] = wedge_of_root[root];
    }
  g.wedge_half_edge.assign(g.wedge_vertex.size(), -1);
  std::vector<double> wedge_angle(g.wedge_vertex.size(), 0.0);
  for (std::size_t t = 0; t < triangles; ++t)
    for (int k = 0; k < 3; ++k) wedge_angle[g.corner_wedge[t][k]] += corner_angle(mesh, Index(t), k);

  // Meta-faces: triangles joined across uncut edges.
  g.face_of_triangle.assign(triangles, -1);
  Index faces = 0;
  for (std::size_t seed = 0; seed < triangles; ++seed) {
    if (g.face_of_triangle[seed] >= 0) continue;
    std::vector<Index> stack{Index(seed)};
    g.face_of_triangle[seed] = faces;
    while (!stack.empty()) {
      Index t = stack.back();
      stack.pop_back();
      for (int i = 0; i < 3; ++i) {
        Index u = adjacency.neighbor[t][i];
        if (u >= 0 && g.cut_half_edge[t][i] < 0 && g.face_of_triangle[u] < 0) {
          g.face_of_triangle[u] = faces;
          stack.push_back(u);
        }
      }
    }
    ++faces;
  }

  // The boundary of each meta-face: from each cut triangle edge a -> b, the
  // next one turns around b inside the face.
  auto next_cut = [&](Index t, int i) {
    return next_around_end(mesh, adjacency, t, i, [&](Index f, int side) { return g.cut_half_edge[f][side] >= 0; });
  };
  // The first triangle edge of each half-edge (leaving its start vertex).
  std::vector<std::pair<Index, int>> first(2 * edges, {-1, -1});
  for (std::size_t t = 0; t < triangles; ++t)
    for (int i = 0; i < 3; ++i) {
      Index h = g.cut_half_edge[t][i];
      if (h < 0) continue;
      const auto& path = g.edge_path[h / 2];
      Index start = g.half_edges[h].forward ? path.front() : path.back();
      Index second = g.half_edges[h].forward ? path[1] : path[path.size() - 2];
      if (mesh.triangles[t][i] == start && mesh.triangles[t][(i + 1) % 3] == second) first[h] = {Index(t), i};
      g.wedge_half_edge[g.corner_wedge[t][i]] = h;
    }
  std::vector<Index> next_half(2 * edges, -1);
  for (std::size_t h = 0; h < 2 * edges; ++h) {
    if (g.half_edges[h].face == -2) continue;
    auto [t, i] = first[h];
    g.half_edges[h].face = g.face_of_triangle[t];
    g.half_edges[h].corner_angle = wedge_angle[g.corner_wedge[t][i]];
    const std::size_t segments = g.edge_path[h / 2].size() - 1;
    for (std::size_t s = 0; s < segments; ++s) std::tie(t, i) = next_cut(t, i);
    next_half[h] = g.cut_half_edge[t][i];
  }

  // Poles: the corner between a meta-edge and its own twin at a meta-vertex
  // no other meta-edge reaches becomes two right-angled corners joined by
  // the pole's side.
  std::vector<int> valence(g.meta_vertex.size(), 0);
  for (const auto& ends : g.edge_ends) ++valence[ends[0]], ++valence[ends[1]];
  for (std::size_t m = 0; m < g.meta_vertex.size(); ++m) {
    if (!poles || valence[m] != 1) continue;
    Index e = 0;
    while (g.edge_ends[e][0] != Index(m) && g.edge_ends[e][1] != Index(m)) ++e;
    Index arriving = g.edge_ends[e][1] == Index(m) ? 2 * e : 2 * e + 1;
    Index leaving = arriving ^ 1;
    if (g.half_edges[arriving].face < 0 || next_half[arriving] != leaving) continue;  // on the mesh boundary
    Index side = Index(g.half_edges.size());
    g.edge_ends.push_back({Index(m), Index(m)});
    g.edge_path.push_back({g.meta_vertex[m]});
    MetaHalfEdge h;
    h.edge = Index(g.edge_path.size() - 1);
    h.face = g.half_edges[arriving].face;
    h.pole_side = true;
    h.corner_angle = std::numbers::pi / 2;
    MetaHalfEdge outside = h;
    outside.forward = false;
    outside.face = -2;
    g.half_edges.push_back(h);
    g.half_edges.push_back(outside);
    g.half_edges[leaving].corner_angle = std::numbers::pi / 2;
    next_half.push_back(leaving);
    next_half.push_back(-1);
    next_half[arriving] = side;
  }
  for (const auto& [m, count] : spec.pole_isolines) {
    if (m < 0 || std::size_t(m) >= g.meta_vertex.size() || valence[m] != 1)
      throw InputError("invalid_graph", "pole_isolines names meta-vertex " + std::to_string(m) +
                                            ", which is not a pole (the end of exactly one meta-edge)",
                       at_field(std::string(kGraphField) + ".poles"));
    if (count < 1)
      throw InputError("invalid_graph", "the pole at meta-vertex " + std::to_string(m) + " needs at least 1 quad around it",
                       at_field(std::string(kGraphField) + ".poles"));
  }

  // Cycles, and the disk test per meta-face: one boundary cycle and Euler
  // characteristic 1 (wedges - edges + triangles of the cut-open face).
  g.face_cycle.assign(std::size_t(faces), {});
  std::vector<int> cycles(std::size_t(faces), 0);
  std::vector<char> visited(g.half_edges.size(), 0);
  for (std::size_t h0 = 0; h0 < g.half_edges.size(); ++h0) {
    if (g.half_edges[h0].face < 0 || visited[h0]) continue;
    Index f = g.half_edges[h0].face;
    ++cycles[f];
    for (Index h = Index(h0); !visited[h]; h = next_half[h]) {
      visited[h] = 1;
      g.face_cycle[f].push_back(h);
    }
  }
  std::vector<long> face_triangles(faces, 0), face_cut_edges(faces, 0), face_wedges(faces, 0);
  std::vector<Index> wedge_face(g.wedge_vertex.size(), -1);
  for (std::size_t t = 0; t < triangles; ++t) {
    Index f = g.face_of_triangle[t];
    ++face_triangles[f];
    for (int i = 0; i < 3; ++i) {
      if (g.cut_half_edge[t][i] >= 0) ++face_cut_edges[f];
      Index w = g.corner_wedge[t][i];
      if (wedge_face[w] < 0) {
        wedge_face[w] = f;
        ++face_wedges[f];
      }
    }
  }
  for (Index f = 0; f < faces; ++f) {
    long euler = face_wedges[f] - (3 * face_triangles[f] + face_cut_edges[f]) / 2 + face_triangles[f];
    if (cycles[f] == 1 && euler == 1) continue;
    std::string bounded = "meta-face " + std::to_string(f) + " (containing triangle " +
                          std::to_string(std::find(g.face_of_triangle.begin(), g.face_of_triangle.end(), f) -
                                         g.face_of_triangle.begin()) +
                          ")";
    if (cycles[f] == 0)
      throw InputError("invalid_graph", bounded + " touches no meta-edge: every connected part of the mesh needs one",
                       at_field(kGraphField));
    throw InputError("invalid_graph",
                     bounded + " is not a disk (" + std::to_string(cycles[f]) + " boundary loops, Euler characteristic " +
                         std::to_string(euler) + "): add meta-edges that cut it" +
                         (cycles[f] == 1 ? " along every handle (homology generator)" : " between its boundary loops"),
                     at_field(kGraphField));
  }
  return g;
}

}  // namespace varimesh::quadrangulate
