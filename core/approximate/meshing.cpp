#include "approximate/meshing.h"

#include "approximate/economy.h"
#include "common/error.h"
#include "common/parallel.h"
#include "mesh/vector_math.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <numeric>
#include <queue>
#include <set>
#include <tuple>
#include <unordered_map>

namespace varimesh::approximate {
namespace {

constexpr Index kBorder = -1;  // the "region" beyond a mesh boundary
// Regions are meshed in parallel from this many input faces (regions write
// only their own vertices). With two threads instead of one, the 1,200-face
// rotor's job (k = 50) went from 4.8 to 4.3 ms and the 446-face joint's from
// 1.5 to 1.4 ms (best of 200 runs); with the threshold at 2,000, both ran on one.
constexpr std::size_t kParallelMeshingFaces = 200;

// A half-edge (face, side) runs from triangles[face][side] to triangles[face][side+1].
struct HalfEdge {
  Index face, side;
};

// The mesh with its partition, and the queries meshing needs.
struct Context {
  const TriangleMesh& mesh;
  const TriangleAdjacency& adjacency;
  const std::vector<Index>& label;

  Index from(HalfEdge h) const { return mesh.triangles[h.face][h.side]; }
  Index to(HalfEdge h) const { return mesh.triangles[h.face][(h.side + 1) % 3]; }
  Index other_side(HalfEdge h) const {
    Index g = adjacency.neighbor[h.face][h.side];
    return g < 0 ? kBorder : label[g];
  }
  bool is_boundary(HalfEdge h) const { return other_side(h) != label[h.face]; }

  // The next boundary half-edge of the same region after h, turning around its end vertex.
  HalfEdge next_boundary(HalfEdge h) const {
    auto [face, side] = next_around_end(mesh, adjacency, h.face, int(h.side),
                                        [&](Index f, int s) { return is_boundary({f, Index(s)}); });
    return {face, Index(side)};
  }
};

// Counts the distinct regions (and the border) around each vertex.
std::vector<bool> find_anchors(const Context& c) {
  const std::size_t n = c.mesh.positions.size();
  std::vector<bool> anchor(n, false);
  std::vector<Index> seen;
  for (std::size_t v = 0; v < n; ++v) {
    seen.clear();
    for (Index k = c.adjacency.vertex_start[v]; k < c.adjacency.vertex_start[v + 1]; ++k) {
      Index f = c.adjacency.vertex_faces[k];
      seen.push_back(c.label[f]);
      for (Index side = 0; side < 3; ++side)
        if (c.adjacency.neighbor[f][side] < 0 &&
            (c.mesh.triangles[f][side] == Index(v) || c.mesh.triangles[f][(side + 1) % 3] == Index(v)))
          seen.push_back(kBorder);
    }
    std::sort(seen.begin(), seen.end());
    anchor[v] = std::unique(seen.begin(), seen.end()) - seen.begin() >= 3;
  }
  return anchor;
}

// Closed loops of boundary half-edges of every region.
std::vector<std::vector<HalfEdge>> boundary_loops(const Context& c) {
  const std::size_t face_count = c.mesh.triangles.size();
  std::vector<std::array<bool, 3>> visited(face_count, {false, false, false});
  std::vector<std::vector<HalfEdge>> loops;
  for (std::size_t f = 0; f < face_count; ++f)
    for (Index side = 0; side < 3; ++side) {
      HalfEdge start{Index(f), side};
      if (visited[f][side] || !c.is_boundary(start)) continue;
      std::vector<HalfEdge> loop;
      HalfEdge h = start;
      do {
        visited[h.face][h.side] = true;
        loop.push_back(h);
        h = c.next_boundary(h);
      } while (!visited[h.face][h.side] && loop.size() <= 3 * face_count);
      loops.push_back(std::move(loop));
    }
  return loops;
}

// Loops with fewer than three anchors get more, spread along the loop, so every
// region boundary becomes a polygon.
void complete_loop_anchors(const Context& c, const std::vector<std::vector<HalfEdge>>& loops, std::vector<bool>& anchor) {
  for (const auto& loop : loops) {
    std::vector<std::size_t> at;
    for (std::size_t i = 0; i < loop.size(); ++i)
      if (anchor[c.from(loop[i])]) at.push_back(i);
    if (at.size() >= 3 || loop.size() < 3) continue;
    std::size_t offset = at.empty() ? 0 : at[0];
    for (std::size_t k = 0; k < 3; ++k) anchor[c.from(loop[(offset + k * loop.size() / 3) % loop.size()])] = true;
  }
}

// An arc: the vertices between two anchors along a region boundary, with the
// regions on its two sides.
struct Arc {
  std::vector<Index> vertices;  // first and last are anchors
  Index left = 0, right = 0;    // region on each side (right may be kBorder)
};

// Appends the arcs of one boundary loop to `arcs`.
void split_loop_into_arcs(const Context& c, const std::vector<HalfEdge>& loop, const std::vector<bool>& anchor,
                          std::vector<Arc>& arcs) {
  std::size_t first = 0;
  while (first < loop.size() && !anchor[c.from(loop[first])]) ++first;
  if (first == loop.size()) return;
  Arc arc;
  for (std::size_t k = 0; k < loop.size(); ++k) {
    const HalfEdge& h = loop[(first + k) % loop.size()];
    if (arc.vertices.empty()) {
      std::size_t length = 1;  // half-edges up to the next anchor: one allocation per arc
      while (!anchor[c.to(loop[(first + k + length - 1) % loop.size()])]) ++length;
      arc.vertices.reserve(length + 1);
      arc.vertices.push_back(c.from(h));
      arc.left = c.label[h.face];
      arc.right = c.other_side(h);
    }
    arc.vertices.push_back(c.to(h));
    if (anchor[c.to(h)]) {
      arcs.push_back(std::move(arc));
      arc = Arc{};
    }
  }
}

std::vector<Arc> split_into_arcs(const Context& c, const std::vector<std::vector<HalfEdge>>& loops,
                                 const std::vector<bool>& anchor) {
  std::vector<Arc> arcs;
  for (const auto& loop : loops) split_loop_into_arcs(c, loop, anchor, arcs);
  return arcs;
}

// The arcs of every loop, in loop order, split again only for the loops of
// dirty regions (an anchor on a boundary marks the regions on both sides).
// `begin[l]` is where loop l's arcs start; the others keep theirs, moved.
void update_arcs(const Context& c, const std::vector<std::vector<HalfEdge>>& loops, const std::vector<bool>& anchor,
                 const std::vector<char>& dirty, std::vector<Arc>& arcs, std::vector<std::size_t>& begin) {
  std::vector<Arc> updated;
  updated.reserve(arcs.size());
  std::vector<std::size_t> updated_begin(loops.size() + 1, 0);
  const bool first = begin.size() != loops.size() + 1;
  for (std::size_t l = 0; l < loops.size(); ++l) {
    updated_begin[l] = updated.size();
    if (first || loops[l].empty() || dirty[c.label[loops[l][0].face]]) {
      split_loop_into_arcs(c, loops[l], anchor, updated);
    } else {
      for (std::size_t a = begin[l]; a < begin[l + 1]; ++a) updated.push_back(std::move(arcs[a]));
    }
  }
  updated_begin[loops.size()] = updated.size();
  arcs = std::move(updated);
  begin = std::move(updated_begin);
}

// Recursive chord subdivision: anchors at the farthest vertex of an arc while
// it deviates from its chord by more than the tolerance (a distance, so arcs
// are split where the error is, not by their length). Arcs whose two ends
// coincide or that duplicate another arc's ends are always split once, so no
// two output edges join the same pair of anchors.
void subdivide_chords(const Context& c, const std::vector<Arc>& arcs, double tolerance, std::vector<bool>& anchor) {
  // tolerance is absolute here: the caller scales it by the bounding-box diagonal.
  std::map<std::pair<Index, Index>, int> ends;
  for (const Arc& a : arcs) {
    if (a.right != kBorder && a.left > a.right) continue;  // each shared arc is listed twice
    auto key = std::minmax(a.vertices.front(), a.vertices.back());
    ++ends[{key.first, key.second}];
  }
  std::vector<std::pair<std::size_t, std::size_t>> stack;
  for (const Arc& a : arcs) {
    if (a.right != kBorder && a.left > a.right) continue;
    const auto& v = a.vertices;
    auto key = std::minmax(v.front(), v.back());
    bool must_split = v.front() == v.back() || ends[{key.first, key.second}] > 1;
    stack.assign(1, {0, v.size() - 1});
    while (!stack.empty()) {
      auto [i, j] = stack.back();
      stack.pop_back();
      if (j <= i + 1) continue;
      const Point3& a0 = c.mesh.positions[v[i]];
      const Point3& a1 = c.mesh.positions[v[j]];
      std::size_t worst = i + 1;
      double worst_distance = -1;
      for (std::size_t k = i + 1; k < j; ++k) {
        double d = distance_to_segment(c.mesh.positions[v[k]], a0, a1);
        if (d > worst_distance) {
          worst_distance = d;
          worst = k;
        }
      }
      bool split = worst_distance > tolerance || (must_split && i == 0 && j == v.size() - 1);
      if (!split) continue;
      if (must_split && i == 0 && j == v.size() - 1 && v.front() == v.back()) worst = (i + j) / 2;
      anchor[v[worst]] = true;
      stack.push_back({i, worst});
      stack.push_back({worst, j});
    }
  }
}

// The point closest to the planes of the incident proxies (pulled slightly
// towards the input vertex so that near-parallel planes stay well posed), or the
// input vertex itself where the proxies meet smoothly or the point strays.
Point3 anchor_position(const Context& c, const Partition& p, const FaceGeometry& faces, Index v, double tolerance,
                       double feature_angle, std::vector<Index>& regions) {
  regions.clear();
  for (Index k = c.adjacency.vertex_start[v]; k < c.adjacency.vertex_start[v + 1]; ++k)
    regions.push_back(c.label[c.adjacency.vertex_faces[k]]);
  std::sort(regions.begin(), regions.end());
  regions.erase(std::unique(regions.begin(), regions.end()), regions.end());
  const Point3& x0 = c.mesh.positions[v];
  Eigen::Vector3d x(x0[0] - faces.origin[0], x0[1] - faces.origin[1], x0[2] - faces.origin[2]);
  constexpr double pull = 0.05;
  Eigen::Matrix3d a = pull * Eigen::Matrix3d::Identity();
  Eigen::Vector3d b = pull * x;
  for (Index r : regions) {
    const Proxy& proxy = p.proxies[r];
    Eigen::Vector3d n(proxy.normal[0], proxy.normal[1], proxy.normal[2]);
    Eigen::Vector3d q(proxy.point[0], proxy.point[1], proxy.point[2]);
    a += n * n.transpose();
    b += n * n.dot(q);
  }
  // Where the incident proxies meet at a crease or corner, their planes' common
  // point is the feature; where they are nearly parallel (a smooth part), the
  // input vertex itself is the better sample of the surface.
  double min_cos = 1;
  for (std::size_t i = 0; i < regions.size(); ++i)
    for (std::size_t j = i + 1; j < regions.size(); ++j) {
      const Vector3 &ni = p.proxies[regions[i]].normal, &nj = p.proxies[regions[j]].normal;
      min_cos = std::min(min_cos, dot(ni, nj));
    }
  if (min_cos > std::cos(feature_angle)) return x0;
  Eigen::Vector3d best = a.ldlt().solve(b);
  // The planes' point is kept only near the input: on a crease or corner of the
  // input it lies on the feature; far from it (fitted planes of curved parts
  // meeting at grazing angles) it would cost more distance than it gains. The
  // bound is half the tolerance, since moving an anchor moves its chords too.
  if (!best.allFinite() || (best - x).norm() > 0.5 * tolerance) return x0;
  return {best[0] + faces.origin[0], best[1] + faces.origin[1], best[2] + faces.origin[2]};
}

// Discrete constrained Delaunay triangulation by flooding: boundary vertices
// first (along the arcs, from their anchors), then region interiors. Each
// vertex takes the colour of its nearest anchor. Regions do not interact (the
// interior flooding stops at region boundaries), so later rounds recolour only
// the `dirty` regions and keep the rest.
struct Coloring {
  std::vector<Index> color;      // the anchor each vertex is nearest to
  std::vector<double> distance;  // its distance along edges
};

// interior_region[v]: the region of a vertex off every region boundary, else -1.
std::vector<Index> interior_regions(const Context& c, const std::vector<std::vector<HalfEdge>>& loops) {
  const std::size_t n = c.mesh.positions.size();
  std::vector<Index> region(n, -1);
  for (std::size_t v = 0; v < n; ++v)
    if (c.adjacency.vertex_start[v] < c.adjacency.vertex_start[v + 1])
      region[v] = c.label[c.adjacency.vertex_faces[c.adjacency.vertex_start[v]]];
  for (const auto& loop : loops)
    for (const HalfEdge& h : loop) region[c.from(h)] = region[c.to(h)] = -1;
  return region;
}

// The vertices of each region off its boundary.
std::vector<std::vector<Index>> interior_vertices(const std::vector<Index>& interior_region, std::size_t regions) {
  std::vector<std::vector<Index>> vertices(regions);
  for (std::size_t v = 0; v < interior_region.size(); ++v)
    if (interior_region[v] >= 0) vertices[interior_region[v]].push_back(Index(v));
  return vertices;
}

// Each vertex's neighbours with the edge lengths, for the floodings of every
// round: the rings of faces list each neighbour twice, and the lengths do not
// change between rounds. Neighbours in the order the ring of faces first
// lists them, so the floodings push (and break ties) as they would walking it.
struct VertexEdges {
  std::vector<Index> start;      // vertex v's edges: [start[v], start[v + 1])
  std::vector<Index> neighbour;
  std::vector<double> length;
};

VertexEdges vertex_edges(const Context& c) {
  const std::size_t n = c.mesh.positions.size();
  VertexEdges edges;
  edges.start.assign(n + 1, 0);
  for (std::size_t u = 0; u < n; ++u) {
    const Index first = Index(edges.neighbour.size());
    for (Index k = c.adjacency.vertex_start[u]; k < c.adjacency.vertex_start[u + 1]; ++k)
      for (Index w : c.mesh.triangles[c.adjacency.vertex_faces[k]]) {
        if (w == Index(u) || std::find(edges.neighbour.begin() + first, edges.neighbour.end(), w) != edges.neighbour.end())
          continue;
        edges.neighbour.push_back(w);
        edges.length.push_back(norm(sub(c.mesh.positions[w], c.mesh.positions[u])));
      }
    edges.start[u + 1] = Index(edges.neighbour.size());
  }
  return edges;
}

void color_vertices(const Context& c, const VertexEdges& edges, const std::vector<Arc>& arcs, const std::vector<bool>& anchor,
                    const std::vector<Index>& interior_region, const std::vector<std::vector<Index>>& region_interior,
                    const std::vector<char>& dirty, Coloring& state) {
  const std::size_t n = c.mesh.positions.size();
  auto& color = state.color;
  auto& distance = state.distance;
  color.resize(n, -1);
  distance.resize(n, INFINITY);
  auto arc_is_dirty = [&](const Arc& a) { return dirty[a.left] || (a.right != kBorder && dirty[a.right]); };
  for (const Arc& arc : arcs)
    if (arc_is_dirty(arc))
      for (Index v : arc.vertices) distance[v] = INFINITY;

  // Boundary: each arc vertex takes the nearer of its arc's two anchors by arc length
  // (the arcs between consecutive anchors after subdivision).
  std::vector<std::vector<const Arc*>> arcs_of(dirty.size());  // the arcs along each region's boundary
  std::vector<double> along;
  for (const Arc& arc : arcs) {
    arcs_of[arc.left].push_back(&arc);
    if (!arc_is_dirty(arc)) continue;
    const auto& v = arc.vertices;
    std::size_t i = 0;
    while (i + 1 < v.size()) {
      std::size_t j = i + 1;
      while (j < v.size() - 1 && !anchor[v[j]]) ++j;
      along.assign(j - i + 1, 0.0);
      for (std::size_t k = i + 1; k <= j; ++k)
        along[k - i] = along[k - i - 1] + norm(sub(c.mesh.positions[v[k]], c.mesh.positions[v[k - 1]]));
      for (std::size_t k = i; k <= j; ++k) {
        double to_start = along[k - i], to_end = along[j - i] - along[k - i];
        Index source = to_start <= to_end ? v[i] : v[j];
        double d = std::min(to_start, to_end);
        if (d < distance[v[k]]) {
          distance[v[k]] = d;
          color[v[k]] = source;
        }
      }
      i = j;
    }
  }

  // Interior: multi-source Dijkstra from each dirty region's coloured boundary
  // and interior anchors (sources of their own colour). Regions write disjoint
  // vertices, so they flood in parallel.
  parallel_for_if(c.label.size() >= kParallelMeshingFaces, dirty.size(), [&](std::size_t r) {
    if (!dirty[r]) return;
    using Item = std::pair<double, Index>;
    thread_local std::vector<Item> heap;  // reused: small models run many regions a round
    heap.clear();
    if (heap.capacity() > (std::size_t(1) << 16)) std::vector<Item>().swap(heap);  // a huge region's: not kept
    auto push = [](Item item) {
      heap.push_back(item);
      std::push_heap(heap.begin(), heap.end(), std::greater<>());
    };
    for (Index v : region_interior[r]) {
      distance[v] = anchor[v] ? 0.0 : INFINITY;
      color[v] = anchor[v] ? v : -1;
      if (anchor[v]) push({0.0, v});
    }
    for (const Arc* arc : arcs_of[r])
      for (Index v : arc->vertices) push({distance[v], v});
    while (!heap.empty()) {
      std::pop_heap(heap.begin(), heap.end(), std::greater<>());
      auto [d, u] = heap.back();
      heap.pop_back();
      if (d > distance[u]) continue;
      for (Index e = edges.start[u]; e < edges.start[u + 1]; ++e) {
        const Index w = edges.neighbour[e];
        if (interior_region[w] != Index(r) || distance[w] == 0) continue;
        const double dw = d + edges.length[e];
        if (dw < distance[w]) {
          distance[w] = dw;
          color[w] = color[u];
          push({dw, w});
        }
      }
    }
  });
}

struct RegionPolygon {
  std::vector<std::vector<Index>> loops;  // anchor cycles (input vertex ids), counter-clockwise seen from outside
};

// Ear clipping of a single anchor loop projected onto the proxy plane.
// Coordinates of the loop's vertices in a basis of the plane orthogonal to `normal`.
std::vector<std::array<double, 2>> project(const TriangleMesh& mesh, const std::vector<Index>& loop, const Vector3& normal) {
  Vector3 u = std::abs(normal[0]) < 0.9 ? Vector3{1, 0, 0} : Vector3{0, 1, 0};
  Vector3 e1 = cross(normal, u);
  double l = norm(e1);
  e1 = {e1[0] / l, e1[1] / l, e1[2] / l};
  Vector3 e2 = cross(normal, e1);
  std::vector<std::array<double, 2>> p;
  for (Index v : loop) p.push_back({dot(mesh.positions[v], e1), dot(mesh.positions[v], e2)});
  return p;
}

double signed_area(const std::vector<std::array<double, 2>>& p) {
  double a = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const auto &q = p[i], &r = p[(i + 1) % p.size()];
    a += q[0] * r[1] - q[1] * r[0];
  }
  return 0.5 * a;
}

// Ear clipping of one anchor loop projected onto the proxy plane. The loop may
// repeat vertices (the bridges to holes): copies of a corner do not block its ear.
std::vector<std::array<Index, 3>> ear_clip(const TriangleMesh& mesh, const std::vector<Index>& loop, const Vector3& normal) {
  std::vector<std::array<Index, 3>> out;
  const std::vector<std::array<double, 2>> p = project(mesh, loop, normal);
  std::vector<std::size_t> idx(loop.size());
  std::iota(idx.begin(), idx.end(), 0);
  auto area2 = [&](std::size_t a, std::size_t b, std::size_t cc) {
    return (p[b][0] - p[a][0]) * (p[cc][1] - p[a][1]) - (p[b][1] - p[a][1]) * (p[cc][0] - p[a][0]);
  };
  std::size_t guard = 0;
  while (idx.size() > 3 && guard++ < 10 * loop.size() * loop.size()) {
    bool clipped = false;
    for (std::size_t i = 0; i < idx.size() && !clipped; ++i) {
      std::size_t a = idx[(i + idx.size() - 1) % idx.size()], b = idx[i], cc = idx[(i + 1) % idx.size()];
      if (area2(a, b, cc) <= 0) continue;
      bool contains = false;
      for (std::size_t q : idx) {
        if (loop[q] == loop[a] || loop[q] == loop[b] || loop[q] == loop[cc]) continue;
        if (area2(a, b, q) >= 0 && area2(b, cc, q) >= 0 && area2(cc, a, q) >= 0) contains = true;
      }
      if (contains) continue;
      out.push_back({loop[a], loop[b], loop[cc]});
      idx.erase(idx.begin() + std::ptrdiff_t(i));
      clipped = true;
    }
    if (!clipped) break;  // not simple in projection: fan the rest
  }
  for (std::size_t i = 1; i + 1 < idx.size(); ++i) out.push_back({loop[idx[0]], loop[idx[i]], loop[idx[i + 1]]});
  return out;
}

// One loop for a region with holes: each hole is joined to the outer loop by a
// bridge from its rightmost vertex to the nearest outer vertex on its right
// (in the proxy plane), walked both ways.
std::vector<Index> bridge_holes(const TriangleMesh& mesh, const std::vector<std::vector<Index>>& loops, const Vector3& normal) {
  std::size_t outer = 0;
  double largest = -INFINITY;
  for (std::size_t i = 0; i < loops.size(); ++i) {
    double a = signed_area(project(mesh, loops[i], normal));
    if (a > largest) largest = a, outer = i;
  }
  std::vector<Index> merged = loops[outer];
  std::vector<std::pair<double, std::size_t>> holes;
  for (std::size_t i = 0; i < loops.size(); ++i)
    if (i != outer) {
      auto p = project(mesh, loops[i], normal);
      double right = -INFINITY;
      for (const auto& q : p) right = std::max(right, q[0]);
      holes.push_back({right, i});
    }
  std::sort(holes.begin(), holes.end(), std::greater<>());
  for (const auto& [right, h] : holes) {
    const auto& hole = loops[h];
    auto hp = project(mesh, hole, normal);
    std::size_t j = std::size_t(std::max_element(hp.begin(), hp.end(), [](const auto& a, const auto& b) { return a[0] < b[0]; }) - hp.begin());
    auto mp = project(mesh, merged, normal);
    std::size_t best = 0;
    double best_distance = INFINITY;
    for (int pass = 0; pass < 2 && !std::isfinite(best_distance); ++pass)
      for (std::size_t i = 0; i < mp.size(); ++i) {
        if (pass == 0 && mp[i][0] < hp[j][0]) continue;
        double d = std::hypot(mp[i][0] - hp[j][0], mp[i][1] - hp[j][1]);
        if (d < best_distance) best_distance = d, best = i;
      }
    std::vector<Index> next(merged.begin(), merged.begin() + std::ptrdiff_t(best) + 1);
    for (std::size_t k = 0; k <= hole.size(); ++k) next.push_back(hole[(j + k) % hole.size()]);
    next.insert(next.end(), merged.begin() + std::ptrdiff_t(best), merged.end());
    merged = std::move(next);
  }
  return merged;
}

// Every edge of the region's anchor loops must be used once, in its direction,
// and every other edge twice in opposite directions: otherwise the flooding
// left a hole or a fold.
bool closes_polygon(const std::vector<std::array<Index, 3>>& triangles, const RegionPolygon& polygon) {
  // Directed edges as sorted integer keys (from, to, loop flag): sorting
  // plain integers is about twice as fast as sorting tuples.
  auto key = [](Index from, Index to, bool loop) {
    return (std::uint64_t(std::uint32_t(from)) << 33) | (std::uint64_t(std::uint32_t(to)) << 1) | std::uint64_t(loop);
  };
  auto from_of = [](std::uint64_t k) { return Index(k >> 33); };
  auto to_of = [](std::uint64_t k) { return Index((k >> 1) & 0xffffffffu); };
  std::vector<std::uint64_t> edges;
  edges.reserve(3 * triangles.size());
  for (const auto& t : triangles)
    for (int i = 0; i < 3; ++i) edges.push_back(key(t[i], t[(i + 1) % 3], false));
  for (const auto& loop : polygon.loops)
    for (std::size_t i = 0; i < loop.size(); ++i) edges.push_back(key(loop[i], loop[(i + 1) % loop.size()], true));
  std::sort(edges.begin(), edges.end());
  auto used = [&](Index from, Index to) {  // whether a triangle uses the directed edge
    return std::binary_search(edges.begin(), edges.end(), key(from, to, false));
  };
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i, in_triangles = 0, in_loops = 0;
    for (; j < edges.size() && (edges[j] >> 1) == (edges[i] >> 1); ++j) (edges[j] & 1 ? in_loops : in_triangles) += 1;
    const Index from = from_of(edges[i]), to = to_of(edges[i]);
    if (in_loops > 1 || in_triangles > 1) return false;
    if (in_loops == 1 && in_triangles == 0) return false;  // a loop edge no triangle uses
    if (in_triangles == 1) {
      const bool twin = used(to, from);
      if (!twin && in_loops == 0) return false;  // an open edge inside the region
      if (twin && in_loops == 1) return false;   // a loop edge covered from both sides
    }
    i = j;
  }
  return true;
}

// Greedy removal of edges between two triangles of one region: best quads first
// (corner angles closest to 90°), only when the quad is convex and does not fold.
PolygonMesh merge_into_quads(const PolygonMesh& triangles) {
  const std::size_t n = triangles.face_count();
  std::map<std::pair<Index, Index>, std::vector<std::pair<Index, int>>> edge_faces;
  for (std::size_t f = 0; f < n; ++f)
    for (int i = 0; i < 3; ++i) {
      Index a = triangles.face(f)[i], b = triangles.face(f)[(i + 1) % 3];
      edge_faces[std::minmax(a, b)].push_back({Index(f), i});
    }
  struct Candidate {
    double score;
    Index f, g;
    std::array<Index, 4> quad;
  };
  std::vector<Candidate> candidates;
  auto corner_cos = [&](Index a, Index b, Index c) {
    Vector3 u = sub(triangles.positions[a], triangles.positions[b]), v = sub(triangles.positions[c], triangles.positions[b]);
    double lu = norm(u), lv = norm(v);
    return lu > 0 && lv > 0 ? dot(u, v) / (lu * lv) : 1.0;
  };
  for (const auto& [edge, uses] : edge_faces) {
    if (uses.size() != 2) continue;
    auto [f, i] = uses[0];
    auto [g, j] = uses[1];
    if (triangles.face_labels[f] != triangles.face_labels[g]) continue;
    const Index* tf = triangles.face(f);
    const Index* tg = triangles.face(g);
    // Quad: tf[i+2], tf[i], tg[j+2], tf[i+1] where tf[i]→tf[i+1] is the shared edge.
    std::array<Index, 4> quad = {tf[(i + 2) % 3], tf[i], tg[(j + 2) % 3], tf[(i + 1) % 3]};
    Vector3 nf = cross(sub(triangles.positions[tf[1]], triangles.positions[tf[0]]),
                       sub(triangles.positions[tf[2]], triangles.positions[tf[0]]));
    bool convex = true;
    double worst = 0;
    for (int k = 0; k < 4; ++k) {
      Index a = quad[(k + 3) % 4], b = quad[k], c = quad[(k + 1) % 4];
      Vector3 turn = cross(sub(triangles.positions[b], triangles.positions[a]), sub(triangles.positions[c], triangles.positions[b]));
      if (dot(turn, nf) <= 0) convex = false;
      worst = std::max(worst, std::abs(corner_cos(a, b, c)));
    }
    if (convex) candidates.push_back({worst, f, g, quad});
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    return a.score < b.score || (a.score == b.score && a.f < b.f);
  });
  std::vector<bool> used(n, false);
  PolygonMesh out;
  out.positions = triangles.positions;
  for (const auto& c : candidates) {
    if (used[c.f] || used[c.g]) continue;
    used[c.f] = used[c.g] = true;
    out.add_face(c.quad.data(), 4);
    out.face_labels.push_back(triangles.face_labels[c.f]);
  }
  for (std::size_t f = 0; f < n; ++f)
    if (!used[f]) {
      out.add_face(triangles.face(f), 3);
      out.face_labels.push_back(triangles.face_labels[f]);
    }
  return out;
}

// The vertex loop of two faces glued along the single edge (u, v) that face a
// runs u -> v and face b runs v -> u.
std::vector<Index> glue(const std::vector<Index>& a, const std::vector<Index>& b, Index u, Index v) {
  std::vector<Index> out;
  std::size_t ia = std::size_t(std::find(a.begin(), a.end(), v) - a.begin());
  for (std::size_t k = 0; k < a.size(); ++k) out.push_back(a[(ia + k) % a.size()]);  // v ... u
  std::size_t ib = std::size_t(std::find(b.begin(), b.end(), u) - b.begin());
  for (std::size_t k = 1; k + 1 < b.size(); ++k) out.push_back(b[(ib + k) % b.size()]);  // after u, up to before v
  return out;
}

// True when the loop turns the same way as `normal` at every corner (straight
// corners allowed): a convex polygon, so it cannot fold.
bool convex(const PolygonMesh& m, const std::vector<Index>& loop, const Vector3& normal) {
  const std::size_t n = loop.size();
  for (std::size_t k = 0; k < n; ++k) {
    const Point3 &a = m.positions[loop[(k + n - 1) % n]], &b = m.positions[loop[k]], &c = m.positions[loop[(k + 1) % n]];
    Vector3 u = sub(b, a), w = sub(c, b);
    double turn = dot(cross(u, w), normal);
    if (turn < -1e-12 * norm(u) * norm(w)) return false;
  }
  return true;
}

// Second pass (2.3.2.8): merge faces of one region across their shared edge
// while the union stays a convex polygon, flattest pairs first.
PolygonMesh merge_into_convex_polygons(const PolygonMesh& quads, const Partition& partition) {
  std::vector<std::vector<Index>> loops;
  std::vector<Index> label;
  for (std::size_t f = 0; f < quads.face_count(); ++f) {
    loops.emplace_back(quads.face(f), quads.face(f) + quads.degree(f));
    label.push_back(quads.face_labels[f]);
  }
  for (bool merged = true; merged;) {
    merged = false;
    std::map<std::pair<Index, Index>, std::vector<Index>> edge_faces;
    for (std::size_t f = 0; f < loops.size(); ++f)
      for (std::size_t k = 0; k < loops[f].size(); ++k)
        edge_faces[std::minmax(loops[f][k], loops[f][(k + 1) % loops[f].size()])].push_back(Index(f));
    std::vector<bool> touched(loops.size(), false);
    for (const auto& [edge, faces] : edge_faces) {
      if (faces.size() != 2) continue;
      Index f = faces[0], g = faces[1];
      if (touched[f] || touched[g] || label[f] != label[g] || loops[f].empty() || loops[g].empty()) continue;
      // Exactly one shared edge, and f runs it u -> v.
      int shared = 0;
      for (std::size_t k = 0; k < loops[f].size(); ++k) {
        auto e = std::minmax(loops[f][k], loops[f][(k + 1) % loops[f].size()]);
        auto it = edge_faces.find({e.first, e.second});
        if (it != edge_faces.end() && std::count(it->second.begin(), it->second.end(), g)) ++shared;
      }
      if (shared != 1) continue;
      Index u = edge.first, v = edge.second;
      auto at = std::find(loops[f].begin(), loops[f].end(), u);
      if (loops[f][std::size_t(at - loops[f].begin() + 1) % loops[f].size()] != v) std::swap(u, v);
      std::vector<Index> joined = glue(loops[f], loops[g], u, v);
      std::set<Index> distinct(joined.begin(), joined.end());
      if (distinct.size() != joined.size()) continue;
      if (!convex(quads, joined, partition.proxies[label[f]].normal)) continue;
      loops[f] = std::move(joined);
      loops[g].clear();
      touched[f] = touched[g] = true;
      merged = true;
    }
  }
  PolygonMesh out;
  out.positions = quads.positions;
  for (std::size_t f = 0; f < loops.size(); ++f)
    if (!loops[f].empty()) {
      out.add_face(loops[f].data(), loops[f].size());
      out.face_labels.push_back(label[f]);
    }
  return out;
}

// The input vertex inside region r (all its faces in r) nearest the middle of u and v.
Index interior_vertex_near(const TriangleMesh& mesh, const std::vector<Index>& label, Index r, Index u, Index v,
                           const std::vector<std::array<Index, 3>>& region_triangles) {
  Point3 middle;
  for (int k = 0; k < 3; ++k) middle[k] = 0.5 * (mesh.positions[u][k] + mesh.positions[v][k]);
  std::vector<char> outside(mesh.positions.size(), 0);
  // A corner of the region's triangles already has triangles of its own: splitting there would overlap them.
  for (const auto& t : region_triangles)
    for (Index w : t) outside[w] = 1;
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    if (label[f] != r)
      for (Index w : mesh.triangles[f]) outside[w] = 1;
  Index best = -1;
  double best_distance = INFINITY;
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    if (label[f] != r) continue;
    for (Index w : mesh.triangles[f]) {
      if (outside[w]) continue;
      double d = norm(sub(mesh.positions[w], middle));
      if (d < best_distance) best_distance = d, best = w;
    }
  }
  return best;
}

// Each region's anchor loops, in the region's own orientation.
// The anchor polygons of the dirty regions, made again (`polygons` has one
// entry per region).
void update_region_polygons(const Context& c, const std::vector<std::vector<HalfEdge>>& loops,
                            const std::vector<bool>& anchor, const std::vector<char>& dirty,
                            std::vector<RegionPolygon>& polygons) {
  for (std::size_t r = 0; r < polygons.size(); ++r)
    if (dirty[r]) polygons[r].loops.clear();
  for (const auto& loop : loops) {
    if (loop.empty() || !dirty[c.label[loop[0].face]]) continue;
    std::vector<Index> anchors;
    for (const HalfEdge& h : loop)
      if (anchor[c.from(h)]) anchors.push_back(c.from(h));
    if (anchors.size() >= 3) polygons[c.label[loop[0].face]].loops.push_back(std::move(anchors));
  }
}

// The triangles of the discrete constrained Delaunay triangulation in one
// region: one per input face whose corners have three different colours.
// `source_face`: the input face each triangle came from.
std::vector<std::array<Index, 3>> extract_triangles(const Context& c, const std::vector<Index>& color,
                                                    const std::vector<Index>& region_faces,
                                                    std::vector<Index>& source_face) {
  std::vector<std::array<Index, 3>> triangles;
  source_face.clear();
  std::vector<std::pair<std::array<Index, 3>, Index>> found;  // (sorted corners, face), in face order
  for (Index f : region_faces) {
    const auto& t = c.mesh.triangles[f];
    Index a = color[t[0]], b = color[t[1]], cc = color[t[2]];
    if (a < 0 || b < 0 || cc < 0 || a == b || b == cc || a == cc) continue;
    std::array<Index, 3> sorted = {a, b, cc};
    std::sort(sorted.begin(), sorted.end());
    found.push_back({sorted, f});
  }
  // Several input faces can carry the same three colours: keep the first.
  std::vector<std::size_t> order(found.size());
  std::iota(order.begin(), order.end(), std::size_t(0));
  std::sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
    return found[x].first < found[y].first || (found[x].first == found[y].first && x < y);
  });
  std::vector<char> keep(found.size(), 0);
  for (std::size_t i = 0; i < order.size(); ++i)
    keep[order[i]] = i == 0 || found[order[i]].first != found[order[i - 1]].first;
  for (std::size_t i = 0; i < found.size(); ++i) {
    if (!keep[i]) continue;
    const auto& t = c.mesh.triangles[found[i].second];
    triangles.push_back({color[t[0]], color[t[1]], color[t[2]]});
    source_face.push_back(found[i].second);
  }
  return triangles;
}

// Twice the area, relative to the squared diagonal, below which a triangle is degenerate.
constexpr double kDegenerateArea = 1e-12;

// A triangle facing away from the surface it stands for is a fold of the
// flooding. That surface's normal is taken as the area-weighted normal of the
// region's input faces at the triangle's three corners plus the face it was
// extracted from: one input face alone is too noisy on scanned models, and the
// proxy normal would reject every region that wraps around a curved part (a
// ring around a tube).
// The surface normal a region's output triangle is compared with.
Vector3 surface_normal(const Context& c, const FaceGeometry& faces, Index region, const std::array<Index, 3>& t,
                       Index source_face) {
  Vector3 reference = source_face >= 0 ? faces.normal[source_face] : Vector3{0, 0, 0};
  for (Index v : t) {
    Vector3 n{0, 0, 0};
    for (Index k = c.adjacency.vertex_start[v]; k < c.adjacency.vertex_start[v + 1]; ++k) {
      Index f = c.adjacency.vertex_faces[k];
      if (c.label[f] != region) continue;
      for (int i = 0; i < 3; ++i) n[i] += faces.area[f] * faces.normal[f][i];
    }
    reference = add(reference, normalized(n, {0, 0, 0}));
  }
  return normalized(reference, {0, 0, 0});
}

bool folded(const Context& c, const FaceGeometry& faces, Index region, const std::array<Index, 3>& t,
            Index source_face, double diagonal) {
  const auto& p = c.mesh.positions;
  Vector3 n = cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]]));
  // n is twice the area: a sliver of three nearly collinear anchors fails too.
  return !(dot(n, surface_normal(c, faces, region, t, source_face)) > kDegenerateArea * diagonal * diagonal);
}

// Two regions may both triangulate with a diagonal between the same two anchors,
// which makes that edge non-manifold. Such a diagonal is flipped inside one of
// the regions when the flip folds nothing and creates no other shared edge, or
// else split at an interior vertex of the region.
std::size_t flip_shared_diagonals(const Context& c, const FaceGeometry& faces, double diagonal,
                                  std::vector<std::vector<std::array<Index, 3>>>& region_triangles) {
  const TriangleMesh& mesh = c.mesh;
  {  // Usually no edge is shared that way: a sort finds out faster than the map below.
    std::vector<std::uint64_t> edges;
    for (const auto& triangles : region_triangles)
      for (const auto& t : triangles)
        for (int i = 0; i < 3; ++i) {
          auto [a, b] = std::minmax(t[i], t[(i + 1) % 3]);
          edges.push_back(std::uint64_t(std::uint32_t(a)) << 32 | std::uint32_t(b));
        }
    std::sort(edges.begin(), edges.end());
    bool shared = false;
    for (std::size_t i = 2; i < edges.size() && !shared; ++i) shared = edges[i] == edges[i - 2];
    if (!shared) return 0;
  }
  using Edge = std::pair<Index, Index>;
  std::map<Edge, int> uses;
  for (const auto& triangles : region_triangles)
    for (const auto& t : triangles)
      for (int i = 0; i < 3; ++i) ++uses[std::minmax(t[i], t[(i + 1) % 3])];
  auto faces_up = [&](const std::array<Index, 3>& t, Index region) { return !folded(c, faces, region, t, -1, diagonal); };
  std::size_t flips = 0;
  for (std::size_t r = 0; r < region_triangles.size(); ++r) {
    auto& triangles = region_triangles[r];
    for (std::size_t i = 0; i < triangles.size(); ++i)
      for (int side = 0; side < 3; ++side) {
        Index u = triangles[i][side], v = triangles[i][(side + 1) % 3], a = triangles[i][(side + 2) % 3];
        if (uses[std::minmax(u, v)] <= 2) continue;
        // The region's other triangle on (u, v) runs v -> u.
        for (std::size_t j = 0; j < triangles.size(); ++j) {
          if (j == i) continue;
          int k = 0;
          while (k < 3 && !(triangles[j][k] == v && triangles[j][(k + 1) % 3] == u)) ++k;
          if (k == 3) continue;
          Index b = triangles[j][(k + 2) % 3];
          std::array<Index, 3> first{a, u, b}, second{b, v, a};
          if (a != b && uses[std::minmax(a, b)] == 0 && faces_up(first, Index(r)) && faces_up(second, Index(r))) {
            uses[std::minmax(u, v)] -= 2;
            uses[std::minmax(a, b)] += 2;
            triangles[i] = first;
            triangles[j] = second;
            ++flips;
            break;
          }
          // No flip: split the diagonal at the region's input vertex nearest its middle.
          Index m = interior_vertex_near(mesh, c.label, Index(r), u, v, triangles);
          if (m < 0 || m == a || m == b) break;
          std::array<Index, 3> pieces[4] = {{u, m, a}, {m, v, a}, {v, m, b}, {m, u, b}};
          bool fine = true;
          for (const auto& t : pieces) fine = fine && faces_up(t, Index(r));
          if (!fine) break;
          // The outer edges keep their counts; (u, v) gives way to four spokes at m.
          uses[std::minmax(u, v)] -= 2;
          for (Index x : {u, v, a, b}) uses[std::minmax(m, x)] += 2;
          triangles[i] = pieces[0];
          triangles[j] = pieces[2];
          triangles.push_back(pieces[1]);
          triangles.push_back(pieces[3]);
          ++flips;
          break;
        }
      }
  }
  return flips;
}

// Two output triangles on the same three anchors with opposite orientations
// (a tiny region and a neighbour that closed over it) enclose nothing and make
// their edges non-manifold: both go, which leaves the surface closed.
void remove_pillows(std::vector<std::vector<std::array<Index, 3>>>& region_triangles) {
  struct Use {
    std::array<Index, 3> corners;  // sorted
    bool even;                     // orientation relative to the sorted order
    std::size_t region, index;
  };
  std::vector<Use> uses;
  for (std::size_t r = 0; r < region_triangles.size(); ++r)
    for (std::size_t i = 0; i < region_triangles[r].size(); ++i) {
      auto t = region_triangles[r][i];
      // Rotate the smallest corner first; then the orientation is whether the rest ascend.
      std::rotate(t.begin(), std::min_element(t.begin(), t.end()), t.end());
      std::array<Index, 3> sorted = t;
      std::sort(sorted.begin(), sorted.end());
      uses.push_back({sorted, t[1] < t[2], r, i});
    }
  std::sort(uses.begin(), uses.end(), [](const Use& a, const Use& b) { return a.corners < b.corners; });
  std::vector<std::vector<char>> drop(region_triangles.size());
  for (std::size_t r = 0; r < region_triangles.size(); ++r) drop[r].assign(region_triangles[r].size(), 0);
  for (std::size_t i = 0; i + 1 < uses.size(); ++i)
    if (uses[i].corners == uses[i + 1].corners && uses[i].even != uses[i + 1].even) {
      drop[uses[i].region][uses[i].index] = drop[uses[i + 1].region][uses[i + 1].index] = 1;
      ++i;
    }
  for (std::size_t r = 0; r < region_triangles.size(); ++r) {
    std::size_t kept = 0;
    for (std::size_t i = 0; i < region_triangles[r].size(); ++i)
      if (!drop[r][i]) region_triangles[r][kept++] = region_triangles[r][i];
    region_triangles[r].resize(kept);
  }
}

// Flips interior edges of folded triangles while a flip unfolds both new
// triangles and creates no duplicate edge. True when no fold is left;
// otherwise `fold_face` is the input face a remaining fold came from.
bool unfold_by_flips(const Context& c, const FaceGeometry& faces, Index region,
                     std::vector<std::array<Index, 3>>& triangles, std::vector<Index>& source_face, double diagonal,
                     Index& fold_face) {
  fold_face = -1;
  auto has_edge = [&](Index a, Index b) {
    for (const auto& t : triangles)
      for (int e = 0; e < 3; ++e)
        if (std::minmax(t[e], t[(e + 1) % 3]) == std::minmax(a, b)) return true;
    return false;
  };
  // Triangles before `unchanged` were checked and left alone by the flips since.
  std::size_t unchanged = 0;
  for (std::size_t attempt = 0; attempt < 2 * triangles.size() + 8; ++attempt) {
    std::size_t i = unchanged;
    while (i < triangles.size() && !folded(c, faces, region, triangles[i], source_face[i], diagonal)) ++i;
    if (i == triangles.size()) return true;
    bool flipped = false;
    for (int side = 0; side < 3 && !flipped; ++side) {
      Index u = triangles[i][side], v = triangles[i][(side + 1) % 3], a = triangles[i][(side + 2) % 3];
      for (std::size_t j = 0; j < triangles.size() && !flipped; ++j) {
        int k = 0;
        while (k < 3 && !(triangles[j][k] == v && triangles[j][(k + 1) % 3] == u)) ++k;
        if (j == i || k == 3) continue;
        Index b = triangles[j][(k + 2) % 3];
        std::array<Index, 3> first{a, u, b}, second{b, v, a};
        if (a == b || has_edge(a, b) || folded(c, faces, region, first, source_face[i], diagonal) ||
            folded(c, faces, region, second, source_face[j], diagonal))
          continue;
        triangles[i] = first;
        triangles[j] = second;
        flipped = true;
        unchanged = std::min(i, j);
      }
    }
    if (!flipped) {
      fold_face = source_face[i];
      return false;
    }
  }
  return false;
}

// Interior anchors: in each anchor's cell (the vertices of its colour) of a
// region, the input vertex farthest from the region's triangles becomes an
// anchor when that distance exceeds the tolerance, so curved regions get
// interior vertices where the flat triangulation strays from the surface.
// The centroids of the region's input faces are measured too (on coarse
// inputs a face can stray from the output by more than its corners do): a
// straying face offers one of its corners off the region's boundary.
// A point is measured against the triangles around the anchors of the
// colours in the rings of its vertices, which cover it. A region gets at most `limit[r]` anchors,
// the farthest first (none when the limit is 0). Returns the vertices added in
// each region.
std::vector<std::vector<Index>> add_interior_anchors(const Context& c, const std::vector<std::vector<Index>>& region_interior,
                                                     const std::vector<std::vector<Index>>& region_faces,
                                                     const std::vector<Index>& interior_region,
                                                     const std::vector<Index>& color,
                                                     const std::vector<std::vector<std::array<Index, 3>>>& region_triangles,
                                                     const std::vector<std::size_t>& limit, double tolerance,
                                                     std::vector<bool>& anchor) {
  const auto& p = c.mesh.positions;
  std::vector<std::vector<Index>> added(region_triangles.size());
  parallel_for_if(c.label.size() >= kParallelMeshingFaces, region_triangles.size(), [&](std::size_t r) {
    if (limit[r] == 0) return;
    const auto& triangles = region_triangles[r];
    std::vector<std::pair<Index, Index>> around;  // (anchor, triangle), sorted: each anchor's triangles in order
    around.reserve(3 * triangles.size());
    for (std::size_t i = 0; i < triangles.size(); ++i)
      for (Index v : triangles[i]) around.push_back({v, Index(i)});
    std::sort(around.begin(), around.end());
    // The farthest vertex offered so far in each anchor's cell. A point nearer
    // than its cell's farthest cannot replace it, so its distance is only
    // needed up to that bar. Cells are looked up among the anchors of the
    // region's triangles (sorted), others (rare) in a short list.
    std::vector<std::pair<Index, std::pair<double, Index>>> farthest, others;  // cell -> (distance, vertex)
    for (const auto& [a, t] : around)
      if (farthest.empty() || farthest.back().first != a) farthest.push_back({a, {tolerance, Index(-1)}});
    auto farthest_in = [&](Index cell) -> std::pair<double, Index>& {
      auto it = std::lower_bound(farthest.begin(), farthest.end(), cell,
                                 [](const auto& entry, Index key) { return entry.first < key; });
      if (it != farthest.end() && it->first == cell) return it->second;
      for (auto& [other, best] : others)
        if (other == cell) return best;
      others.push_back({cell, {tolerance, Index(-1)}});
      return others.back().second;
    };
    // The distance from q to the triangles around colours[from..], once it
    // is known to exceed `bar` (else some value at most the bar).
    auto distance_above = [&](const Point3& q, const std::vector<Index>& colours, double bar, std::size_t from = 0) {
      assert(bar >= 0);  // compared squared
      const double squared_bar = bar * bar;
      double squared = INFINITY;
      for (std::size_t i = from; i < colours.size(); ++i) {
        const Index a = colours[i];
        auto it = std::lower_bound(around.begin(), around.end(), std::pair<Index, Index>{a, Index(-1)});
        for (; it != around.end() && it->first == a; ++it) {
          const auto& t = triangles[it->second];
          squared = std::min(squared, squared_distance_to_triangle(q, p[t[0]], p[t[1]], p[t[2]]));
          if (squared <= squared_bar) return std::min(bar, std::sqrt(squared));  // at most the bar, whatever the rounding
        }
      }
      return std::sqrt(squared);
    };
    auto offer = [&](Index v, double d) {
      auto& best = farthest_in(color[v]);
      if (d > best.first && std::isfinite(d)) best = {d, v};
    };
    std::vector<Index> colours;
    auto add_colour = [&](Index u) {
      if (color[u] >= 0 && std::find(colours.begin(), colours.end(), color[u]) == colours.end()) colours.push_back(color[u]);
    };
    auto add_ring_colours = [&](Index v) {
      for (Index k = c.adjacency.vertex_start[v]; k < c.adjacency.vertex_start[v + 1]; ++k)
        for (Index u : c.mesh.triangles[c.adjacency.vertex_faces[k]]) add_colour(u);
    };
    // Most points lie within the bar of a triangle around their own colours'
    // anchors; the ring colours, dearer to gather than that test, are only
    // needed for the others. The result is the same either way.
    for (Index v : region_interior[r]) {
      if (anchor[v] || color[v] < 0) continue;
      const double bar = farthest_in(color[v]).first;
      colours.assign(1, color[v]);
      const double own = distance_above(p[v], colours, bar);
      if (own <= bar) continue;
      add_ring_colours(v);  // appends only colours not measured yet
      offer(v, std::min(own, distance_above(p[v], colours, bar, 1)));
    }
    for (Index f : region_faces[r]) {
      const auto& t = c.mesh.triangles[f];
      // A corner off the region's boundary, else one on it (which changes the
      // neighbouring region too: a region of a few faces may have no other).
      Index candidate = -1;
      for (Index v : t)
        if (!anchor[v] && color[v] >= 0 && (candidate < 0 || interior_region[v] == Index(r))) candidate = v;
      if (candidate < 0) continue;
      const double bar = farthest_in(color[candidate]).first;
      const Point3 centroid{(p[t[0]][0] + p[t[1]][0] + p[t[2]][0]) / 3, (p[t[0]][1] + p[t[1]][1] + p[t[2]][1]) / 3,
                            (p[t[0]][2] + p[t[1]][2] + p[t[2]][2]) / 3};
      colours.clear();
      for (Index v : t) add_colour(v);
      const double own = distance_above(centroid, colours, bar);
      if (own <= bar) continue;
      const std::size_t measured = colours.size();
      for (Index v : t) add_ring_colours(v);
      offer(candidate, std::min(own, distance_above(centroid, colours, bar, measured)));
    }
    // The cells' farthest points, farthest first.
    std::vector<std::pair<double, Index>> candidates;
    for (const auto* list : {&farthest, &others})
      for (const auto& [cell, best] : *list)
        if (best.second >= 0) candidates.push_back(best);
    std::sort(candidates.begin(), candidates.end(), std::greater<>());
    for (std::size_t k = 0; k < std::min(limit[r], candidates.size()); ++k) added[r].push_back(candidates[k].second);
  });
  for (auto& vertices : added) {  // a boundary vertex two regions chose counts for the first
    std::erase_if(vertices, [&](Index v) { return anchor[v]; });
    for (Index v : vertices) anchor[v] = true;
  }
  return added;
}

// Rounds of arc splitting around regions the flooding cannot triangulate.
constexpr int kRefinementRounds = 6;
// Rounds of interior anchor insertion (at most one anchor per anchor cell a round).
constexpr int kInteriorRounds = 4;
// Deviations below this fraction of the diagonal count as straight (or flat).
constexpr double kStraight = 1e-6;

// The interior vertex of an arc farthest from its chord, and that distance.
std::pair<Index, double> farthest_from_chord(const TriangleMesh& mesh, const std::vector<Index>& arc) {
  std::pair<Index, double> worst{arc[1], -1.0};
  for (std::size_t k = 1; k + 1 < arc.size(); ++k) {
    double d = distance_to_segment(mesh.positions[arc[k]], mesh.positions[arc.front()], mesh.positions[arc.back()]);
    if (d > worst.second) worst = {arc[k], d};
  }
  return worst;
}

// Anchors that help the failing regions' flooding: the farthest vertex of
// each of their curved arcs, the corner of the input face where a region's
// flooding folds that is farthest from its anchor, and each failing region's
// deepest point. More sites make the flooding's dual a valid triangulation.
// `mark(r)` flags the regions that must be flooded again.
template <typename Mark>
void add_refinement_anchors(const Context& c, const std::vector<Arc>& arcs, const std::vector<Index>& interior_region,
                            const Coloring& coloring, const std::vector<char>& failing,
                            const std::vector<Index>& fold_face, double diagonal, std::vector<bool>& anchor,
                            Meshing& result, Mark&& mark) {
  auto refine = [&](Index r) { return r != kBorder && failing[r]; };
  auto add = [&](Index v) {
    anchor[v] = true;
    ++result.anchors_added;
  };
  for (const Arc& arc : arcs)
    if (arc.vertices.size() > 2 && (refine(arc.left) || refine(arc.right))) {
      // A straight arc is left alone: splitting it would only make degenerate triangles.
      auto [vertex, deviation] = farthest_from_chord(c.mesh, arc.vertices);
      if (deviation <= kStraight * diagonal || anchor[vertex]) continue;
      add(vertex);
      mark(arc.left);
      mark(arc.right);
    }
  for (std::size_t r = 0; r < failing.size(); ++r) {
    if (!refine(Index(r)) || fold_face[r] < 0) continue;
    Index best = -1;
    for (Index v : c.mesh.triangles[fold_face[r]])
      if (!anchor[v] && (best < 0 || coloring.distance[v] > coloring.distance[best])) best = v;
    if (best < 0) continue;
    add(best);
    if (interior_region[best] >= 0) {
      mark(Index(r));
    } else {  // on an arc: every region around it changes
      for (Index k = c.adjacency.vertex_start[best]; k < c.adjacency.vertex_start[best + 1]; ++k)
        mark(c.label[c.adjacency.vertex_faces[k]]);
    }
  }
  std::vector<std::pair<double, Index>> deepest(failing.size(), {0.0, -1});
  for (std::size_t v = 0; v < interior_region.size(); ++v) {
    Index r = interior_region[v];
    if (r >= 0 && refine(r) && !anchor[v] && std::isfinite(coloring.distance[v]) &&
        coloring.distance[v] > deepest[r].first)
      deepest[r] = {coloring.distance[v], Index(v)};
  }
  for (std::size_t r = 0; r < failing.size(); ++r)
    if (deepest[r].second >= 0) {
      add(deepest[r].second);
      mark(Index(r));
    }
}

// Ear clipping of a region's anchor loops (its holes bridged to the outer loop).
std::vector<std::array<Index, 3>> clip_region(const TriangleMesh& mesh, const RegionPolygon& polygon, const Vector3& normal) {
  const auto& loops = polygon.loops;
  return ear_clip(mesh, loops.size() == 1 ? loops[0] : bridge_holes(mesh, loops, normal), normal);
}

// True when every triangle faces the same way as `normal` and is not degenerate.
bool faces_plane(const TriangleMesh& mesh, const std::vector<std::array<Index, 3>>& triangles, const Vector3& normal,
                 double diagonal) {
  for (const auto& t : triangles) {
    Vector3 n = cross(sub(mesh.positions[t[1]], mesh.positions[t[0]]), sub(mesh.positions[t[2]], mesh.positions[t[0]]));
    if (!(dot(n, normal) > kDegenerateArea * diagonal * diagonal)) return false;
  }
  return true;
}

// sqrt(∫ d(x, proxy plane)² dA / area) over the partition.
double rms_distance_to_proxies(const FaceGeometry& faces, const Partition& partition) {
  double error = 0, area = 0;
  for (std::size_t f = 0; f < faces.area.size(); ++f) {
    error += face_error(faces, Index(f), partition.proxies[partition.face_label[f]], Metric::L2);
    area += faces.area[f];
  }
  return area > 0 ? std::sqrt(error / area) : 0.0;
}

// The regions' triangles, by rounds of flooding. The flooding triangulates a
// region only when its anchors are dense enough for the region's shape: where
// it fails (a hole or a fold that edge flips cannot undo), the curved arcs
// around the region and its deepest point get anchors and the region is
// flooded again. Regions that triangulate get interior anchors where the
// surface strays from their triangles by more than the tolerance. Each round
// refloods only the regions that changed; regions still failing after the
// refinement rounds are ear-clipped.
std::vector<std::vector<std::array<Index, 3>>> triangulate_regions(
    const Context& c, const FaceGeometry& faces, const Partition& partition,
    const std::vector<std::vector<HalfEdge>>& loops, double tolerance, double diagonal, std::vector<bool>& anchor,
    Meshing& result, Progress& progress) {
  const std::size_t regions = partition.proxies.size();
  std::vector<std::vector<Index>> region_faces(regions);
  for (std::size_t f = 0; f < c.label.size(); ++f) region_faces[c.label[f]].push_back(Index(f));
  const std::vector<Index> interior_region = interior_regions(c, loops);
  // Regions whose vertices all lie within the tolerance of their proxy plane.
  std::vector<bool> flat(regions, true);
  for (std::size_t r = 0; r < regions; ++r) {
    const Proxy& proxy = partition.proxies[r];  // relative to faces.origin
    for (Index f : region_faces[r])
      for (const Point3& corner : faces.corners[f])
        if (std::abs(dot(sub(corner, proxy.point), proxy.normal)) > tolerance) flat[r] = false;
  }

  std::vector<std::vector<std::array<Index, 3>>> region_triangles(regions);
  std::vector<RegionPolygon> polygons(regions);
  std::vector<Arc> arcs;
  std::vector<std::size_t> arc_begin;  // where each loop's arcs start in `arcs`
  const std::vector<std::vector<Index>> region_interior = interior_vertices(interior_region, regions);
  const VertexEdges edges = vertex_edges(c);
  Coloring coloring;
  // Flags per region, as char: regions are processed in parallel.
  std::vector<char> dirty(regions, 1), failing(regions, 0), clipped(regions, 0);
  std::vector<Index> fold_face(regions, -1);  // where a failing region's flooding folds
  std::vector<std::vector<Index>> interior_added(regions);  // in the last round, per region
  // Interior anchors a region may get in the next round: a batch that breaks
  // its triangulation is taken back and retried one anchor at a time; a single
  // anchor that breaks it ends the region's interior anchors.
  std::vector<std::size_t> interior_limit(regions, std::numeric_limits<std::size_t>::max());
  std::vector<char> interior_unchecked(regions, 1);  // recoloured since its last interior check
  int refinement_rounds = 0, interior_rounds = 0;
  for (int round = 0;; ++round) {
    progress.check_cancelled();
    update_arcs(c, loops, anchor, dirty, arcs, arc_begin);
    update_region_polygons(c, loops, anchor, dirty, polygons);
    progress.report("flooding", 0.3 + 0.6 * std::min(1.0, round / double(2 * (kRefinementRounds + kInteriorRounds))));
    color_vertices(c, edges, arcs, anchor, interior_region, region_interior, dirty, coloring);
    parallel_for_if(c.label.size() >= kParallelMeshingFaces, regions, [&](std::size_t r) {
      if (!dirty[r]) return;
      interior_unchecked[r] = 1;
      std::vector<Index> source_face;
      region_triangles[r] = extract_triangles(c, coloring.color, region_faces[r], source_face);
      failing[r] = !polygons[r].loops.empty() &&
                   (!closes_polygon(region_triangles[r], polygons[r]) ||
                    !unfold_by_flips(c, faces, Index(r), region_triangles[r], source_face, diagonal, fold_face[r]));
      clipped[r] = 0;
      if (failing[r] && flat[r]) {
        // A flat region is ear-clipped as it is (no extra vertices) when that
        // gives a valid polygon; curved ones get more anchors instead.
        auto triangles = clip_region(c.mesh, polygons[r], partition.proxies[r].normal);
        if (closes_polygon(triangles, polygons[r]) && faces_plane(c.mesh, triangles, partition.proxies[r].normal, diagonal)) {
          region_triangles[r] = std::move(triangles);
          failing[r] = 0;
          clipped[r] = 1;
        }
      }
    });
    const bool any_failing = std::count(failing.begin(), failing.end(), 1) > 0;
    std::vector<char> changed(regions, 0);
    bool any_change = false;
    auto mark = [&](Index r) {
      if (r == kBorder) return;
      changed[r] = 1;
      any_change = true;
    };
    auto mark_around = [&](Index v) {  // every region an anchor at v changes
      for (Index k = c.adjacency.vertex_start[v]; k < c.adjacency.vertex_start[v + 1]; ++k)
        mark(c.label[c.adjacency.vertex_faces[k]]);
    };

    // Interior anchors that broke their region's triangulation are taken back.
    for (std::size_t r = 0; r < regions; ++r) {
      if (dirty[r] && (failing[r] || clipped[r]) && !interior_added[r].empty()) {
        for (Index v : interior_added[r]) {
          anchor[v] = false;
          mark_around(v);
        }
        result.interior_anchors -= interior_added[r].size();
        interior_limit[r] = interior_added[r].size() > 1 ? 1 : 0;
        interior_unchecked[r] = 1;
      }
      interior_added[r].clear();
    }
    if (!any_change && any_failing && refinement_rounds < kRefinementRounds) {
      ++refinement_rounds;
      add_refinement_anchors(c, arcs, interior_region, coloring, failing, fold_face, diagonal, anchor, result, mark);
    }
    if (!any_change && interior_rounds < kInteriorRounds) {
      ++interior_rounds;
      std::vector<std::size_t> limit(regions, 0);
      for (std::size_t r = 0; r < regions; ++r)
        if (interior_unchecked[r] && !failing[r] && !clipped[r]) limit[r] = interior_limit[r];
      interior_added = add_interior_anchors(c, region_interior, region_faces, interior_region, coloring.color, region_triangles,
                                            limit, tolerance, anchor);
      std::fill(interior_unchecked.begin(), interior_unchecked.end(), 0);
      for (std::size_t r = 0; r < regions; ++r)
        if (!interior_added[r].empty()) {
          result.interior_anchors += interior_added[r].size();
          for (Index v : interior_added[r]) mark_around(v);
        }
    }
    if (any_change) {
      dirty = std::move(changed);
      continue;
    }
    break;
  }

  // Still failing: ear clipping when it covers the polygon exactly once, else
  // the flooding's own triangles when they do (a fold is better than a hole),
  // else ear clipping anyway.
  for (std::size_t r = 0; r < regions; ++r) {
    if (!failing[r]) continue;
    auto clipped_triangles = clip_region(c.mesh, polygons[r], partition.proxies[r].normal);
    if (closes_polygon(clipped_triangles, polygons[r]) || !closes_polygon(region_triangles[r], polygons[r]))
      region_triangles[r] = std::move(clipped_triangles);
  }
  result.regions_fallback = std::size_t(std::count(failing.begin(), failing.end(), 1)) +
                            std::size_t(std::count(clipped.begin(), clipped.end(), 1));
  return region_triangles;
}

// A triangle of three (nearly) collinear output vertices, which the ear
// clipping of a curved region's projection can leave, flips its longest edge
// with the region's triangle across it when both new triangles have area and
// face the way that neighbour did. Works on the output positions (anchors
// placed on the proxy planes can line up where the input vertices did not).
// Returns the flips made.
std::size_t flip_degenerate_triangles(PolygonMesh& triangles, double diagonal) {
  const auto& p = triangles.positions;
  auto& corners = triangles.face_vertices;  // three per face
  const std::size_t faces = triangles.face_count();
  auto doubled_normal = [&](Index a, Index b, Index c) { return cross(sub(p[b], p[a]), sub(p[c], p[a])); };
  const double min_doubled_area = kDegenerateArea * diagonal * diagonal;
  auto degenerate = [&](std::size_t f) {
    return !(norm(doubled_normal(corners[3 * f], corners[3 * f + 1], corners[3 * f + 2])) > min_doubled_area);
  };
  std::vector<std::size_t> bad;
  for (std::size_t f = 0; f < faces; ++f)
    if (degenerate(f)) bad.push_back(f);
  if (bad.empty()) return 0;
  std::map<std::pair<Index, Index>, std::size_t> face_of;  // directed edge -> face
  for (std::size_t f = 0; f < faces; ++f)
    for (int i = 0; i < 3; ++i) face_of[{corners[3 * f + i], corners[3 * f + (i + 1) % 3]}] = f;
  std::size_t flips = 0;
  for (std::size_t f : bad) {
    if (!degenerate(f)) continue;
    // Rotate so that c -> a is the longest edge and b the vertex between.
    int longest = 0;
    double length = -1;
    for (int i = 0; i < 3; ++i) {
      double l = norm(sub(p[corners[3 * f + (i + 1) % 3]], p[corners[3 * f + i]]));
      if (l > length) length = l, longest = i;
    }
    const Index c = corners[3 * f + longest], a = corners[3 * f + (longest + 1) % 3], b = corners[3 * f + (longest + 2) % 3];
    auto across = face_of.find({a, c});
    if (across == face_of.end()) continue;
    const std::size_t g = across->second;
    if (triangles.face_labels[g] != triangles.face_labels[f]) continue;
    Index d = -1;
    for (int i = 0; i < 3; ++i)
      if (corners[3 * g + i] != a && corners[3 * g + i] != c) d = corners[3 * g + i];
    if (d < 0 || d == b || face_of.count({b, d}) || face_of.count({d, b})) continue;
    const Vector3 facing = doubled_normal(a, c, d);
    const Vector3 first = doubled_normal(a, b, d), second = doubled_normal(b, c, d);
    if (!(norm(first) > min_doubled_area && norm(second) > min_doubled_area && dot(first, facing) > 0 &&
          dot(second, facing) > 0))
      continue;
    for (auto [u, v] : {std::pair{a, b}, {b, c}, {c, a}, {a, c}, {c, d}, {d, a}}) face_of.erase({u, v});
    const Index new_f[3] = {a, b, d}, new_g[3] = {b, c, d};
    for (int i = 0; i < 3; ++i) corners[3 * f + i] = new_f[i], corners[3 * g + i] = new_g[i];
    for (std::size_t h : {f, g})
      for (int i = 0; i < 3; ++i) face_of[{corners[3 * h + i], corners[3 * h + (i + 1) % 3]}] = h;
    ++flips;
  }
  return flips;
}

}  // namespace

void check_meshing_options(const MeshingOptions& options) {
  if (options.fit_vertices && options.polygons)
    throw InputError("fit_vertices_with_polygons",
                     "vertex fitting moves vertices off their regions' planes, so it applies to triangle output only; "
                     "ask for output triangles or leave fit_vertices off",
                     at_field("params.fit_vertices"));
}

Meshing mesh_proxies(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FaceGeometry& faces,
                     const Partition& partition, const MeshingOptions& options, Progress& progress) {
  check_meshing_options(options);
  CancelPoller poller(progress);
  Context c{mesh, adjacency, partition.face_label};
  progress.report("anchors", 0.0);
  std::vector<bool> anchor = find_anchors(c);
  auto loops = boundary_loops(c);
  complete_loop_anchors(c, loops, anchor);
  const double diagonal = bounding_box_diagonal(mesh.positions);
  const double relative_tolerance =
      options.chord_tolerance ? *options.chord_tolerance
                              : std::clamp(0.5 * rms_distance_to_proxies(faces, partition) / diagonal, 1e-6, 0.01);
  const double tolerance = relative_tolerance * diagonal;
  subdivide_chords(c, split_into_arcs(c, loops, anchor), tolerance, anchor);
  progress.check_cancelled();

  Meshing result;
  result.tolerance = relative_tolerance;
  std::vector<std::vector<std::array<Index, 3>>> region_triangles =
      triangulate_regions(c, faces, partition, loops, tolerance, diagonal, anchor, result, progress);
  flip_shared_diagonals(c, faces, diagonal, region_triangles);
  remove_pillows(region_triangles);

  // Output vertices: the anchors, at their optimal positions.
  std::vector<Index> output_index(mesh.positions.size(), -1);
  std::vector<Index> scratch;
  PolygonMesh triangles;
  for (std::size_t r = 0; r < region_triangles.size(); ++r)
    for (const auto& t : region_triangles[r]) {
      Index ids[3];
      for (int i = 0; i < 3; ++i) {
        Index v = t[i];
        if (output_index[v] < 0) {
          output_index[v] = Index(triangles.positions.size());
          triangles.positions.push_back(options.anchor_placement == MeshingOptions::AnchorPlacement::InputVertex
                                            ? mesh.positions[v]
                                            : anchor_position(c, partition, faces, v, tolerance, options.feature_angle_degrees * 3.14159265358979 / 180, scratch));
          result.anchor_vertex.push_back(v);
        }
        ids[i] = output_index[v];
      }
      triangles.add_face(ids, 3);
      triangles.face_labels.push_back(Index(r));
    }
  result.degenerate_flips = flip_degenerate_triangles(triangles, diagonal);
  if (options.economy) {
    progress.report("economy", 0.85, {{"vertices", double(triangles.positions.size())}});
    result.vertices_removed = remove_redundant_vertices(triangles, result.anchor_vertex, mesh, tolerance, progress);
  }
  progress.report("polygons", 0.9);
  result.mesh = options.polygons ? merge_into_convex_polygons(merge_into_quads(triangles), partition) : std::move(triangles);
  progress.report("meshing done", 1.0);
  return result;
}

}  // namespace varimesh::approximate
