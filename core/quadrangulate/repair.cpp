#include "quadrangulate/repair.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <optional>
#include <unordered_map>
#include <unordered_set>

#include "mesh/convert.h"
#include "mesh/vector_math.h"

namespace varimesh::quadrangulate {
namespace {

using Polygon = std::vector<Index>;

std::uint64_t edge_key(Index a, Index b) {
  return (std::uint64_t(std::uint32_t(std::min(a, b))) << 32) | std::uint32_t(std::max(a, b));
}

// No corner repeated.
bool simple_polygon(const Polygon& f) {
  Polygon sorted = f;
  std::sort(sorted.begin(), sorted.end());
  return std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end();
}

bool simple_quad(const Polygon& f) { return f.size() == 4 && simple_polygon(f); }

// Drops repeated consecutive corners, and slits: a face that runs a -> b -> a
// along an edge no other face uses (a dangling edge, or a fold's flap) loses
// b and the second a.
std::size_t drop_slits(std::vector<Polygon>& faces) {
  std::unordered_map<std::uint64_t, int> uses;
  for (const auto& f : faces)
    for (std::size_t i = 0; i < f.size(); ++i) ++uses[edge_key(f[i], f[(i + 1) % f.size()])];
  std::size_t dropped = 0;
  for (auto& f : faces) {
    for (bool changed = true; changed && f.size() >= 3;) {
      changed = false;
      const std::size_t n = f.size();
      std::unordered_map<std::uint64_t, int> own;
      for (std::size_t i = 0; i < n; ++i) ++own[edge_key(f[i], f[(i + 1) % n])];
      for (std::size_t i = 0; i < n; ++i) {
        const Index previous = f[(i + n - 1) % n], here = f[i], next = f[(i + 1) % n];
        if (here == next) {
          f.erase(f.begin() + std::ptrdiff_t(i));
          changed = true;
          break;
        }
        const std::uint64_t edge = edge_key(here, next);
        if (previous == next && uses[edge] == own[edge]) {
          uses[edge] -= 2;
          const std::size_t second = (i + 1) % n;
          f.erase(f.begin() + std::ptrdiff_t(std::max(i, second)));
          f.erase(f.begin() + std::ptrdiff_t(std::min(i, second)));
          ++dropped;
          changed = true;
          break;
        }
      }
    }
  }
  return dropped;
}

struct EdgeUse {
  Index face;
  Index from, to;  // the half-edge's direction in that face
};

struct Boundary {
  Polygon loop;
  long euler = 0;
};

class Patcher {
 public:
  Patcher(std::vector<Polygon>& faces, std::vector<Point3>& positions)
      : faces_(faces), positions_(positions), vertex_faces_(positions.size()) {
    for (std::size_t f = 0; f < faces_.size(); ++f) {
      add_face_edges(Index(f));
      for (Index v : faces_[f]) vertex_faces_[v].push_back(Index(f));
    }
  }

  // Every face sharing a corner with a face of `patch`.
  std::vector<Index> ring(const std::vector<Index>& patch) const {
    std::unordered_set<Index> in(patch.begin(), patch.end());
    std::vector<Index> grown = patch;
    for (Index f : patch)
      for (Index v : faces_[f])
        for (Index g : vertex_faces_[v])
          if (in.insert(g).second) grown.push_back(g);
    return grown;
  }

  // The boundary of a patch whose faces meet manifold-like along a single
  // simple loop (oriented as its faces), and the patch's Euler characteristic
  // (1 for a disk); an empty loop otherwise.
  Boundary boundary(const std::vector<Index>& patch) const {
    std::unordered_set<Index> in(patch.begin(), patch.end());
    std::unordered_map<Index, Index> next;  // boundary half-edges, from -> to
    std::unordered_set<std::uint64_t> edges;
    std::unordered_set<Index> corners;
    for (Index f : patch) {
      const Polygon& p = faces_[f];
      for (std::size_t i = 0; i < p.size(); ++i) {
        const Index a = p[i], b = p[(i + 1) % p.size()];
        corners.insert(a);
        edges.insert(edge_key(a, b));
        int inside = 0, opposite = 0;
        for (const EdgeUse& u : edges_.at(edge_key(a, b))) {
          if (!in.count(u.face)) continue;
          ++inside;
          opposite += (u.from == b);
        }
        if (inside > 2 || (inside == 2 && opposite != 1)) return {};  // non-manifold or misoriented inside
        if (inside == 1) {
          if (next.count(a)) return {};  // the boundary touches itself
          next[a] = b;
        }
      }
    }
    if (next.empty()) return {};
    const long euler = long(corners.size()) - long(edges.size()) + long(patch.size());
    Polygon loop{next.begin()->first};
    for (Index v = next.at(loop[0]); v != loop[0]; v = next.at(v)) {
      if (loop.size() > next.size() || !next.count(v)) return {};
      loop.push_back(v);
    }
    if (loop.size() != next.size()) return {};  // more than one loop
    return {std::move(loop), euler};
  }

  // Faces on a shortest path (across edges) from `from` to any face of
  // `target`, ends included; empty when none is reachable.
  std::vector<Index> path(const std::vector<Index>& from, const std::vector<char>& target) const {
    std::vector<Index> parent(faces_.size(), -2);
    std::deque<Index> queue;
    for (Index f : from) {
      parent[f] = -1;
      queue.push_back(f);
    }
    while (!queue.empty()) {
      const Index f = queue.front();
      queue.pop_front();
      if (target[f]) {
        std::vector<Index> faces;
        for (Index g = f; g >= 0; g = parent[g]) faces.push_back(g);
        return faces;
      }
      const Polygon& p = faces_[f];
      for (std::size_t i = 0; i < p.size(); ++i)
        for (const EdgeUse& u : edges_.at(edge_key(p[i], p[(i + 1) % p.size()])))
          if (parent[u.face] == -2) {
            parent[u.face] = f;
            queue.push_back(u.face);
          }
    }
    return {};
  }

  // Replaces the patch's faces by quads over its boundary loop.
  void refill(const std::vector<Index>& patch, const Polygon& loop) {
    for (Index f : patch) {
      remove_face_edges(f);
      for (Index v : faces_[f]) {
        auto& around = vertex_faces_[v];
        around.erase(std::remove(around.begin(), around.end(), f), around.end());
      }
      faces_[f].clear();
    }
    split(loop);
  }

 private:
  void add_face_edges(Index f) {
    const Polygon& p = faces_[f];
    for (std::size_t i = 0; i < p.size(); ++i)
      edges_[edge_key(p[i], p[(i + 1) % p.size()])].push_back({f, p[i], p[(i + 1) % p.size()]});
  }
  void remove_face_edges(Index f) {
    const Polygon& p = faces_[f];
    for (std::size_t i = 0; i < p.size(); ++i) {
      auto it = edges_.find(edge_key(p[i], p[(i + 1) % p.size()]));
      if (it == edges_.end()) continue;  // the face used this edge twice
      auto& uses = it->second;
      uses.erase(std::remove_if(uses.begin(), uses.end(), [&](const EdgeUse& u) { return u.face == f; }), uses.end());
      if (uses.empty()) edges_.erase(it);
    }
  }
  void emit(Polygon quad) {
    const Index f = Index(faces_.size());
    for (Index v : quad) {
      if (std::size_t(v) >= vertex_faces_.size()) vertex_faces_.resize(std::size_t(v) + 1);
      vertex_faces_[v].push_back(f);
    }
    faces_.push_back(std::move(quad));
    add_face_edges(f);
  }

  // An even loop into quads: the shortest diagonal that leaves two even loops
  // and is not an edge already (one that cuts off a quad with a flat or
  // reflex corner only when nothing else is left); a centre vertex when there
  // is none.
  void split(const Polygon& loop) {
    const std::size_t n = loop.size();
    if (n == 4) {
      emit(loop);
      return;
    }
    double best = std::numeric_limits<double>::infinity();
    std::size_t bi = 0, bj = 0;
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = i + 3; j + 3 <= i + n; j += 2) {
        const Index a = loop[i], b = loop[j % n];
        if (edges_.count(edge_key(a, b))) continue;
        double cost = norm(sub(positions_[a], positions_[b]));
        const bool cuts_quad = j - i == 3 || i + n - j == 3;
        if (cuts_quad && !well_shaped(j - i == 3 ? Polygon{a, loop[(i + 1) % n], loop[(i + 2) % n], b}
                                                 : Polygon{b, loop[(j + 1) % n], loop[(j + 2) % n], a}))
          cost += kFlatPenalty;
        if (cost < best) best = cost, bi = i, bj = j;
      }
    if (std::isfinite(best)) {
      Polygon first, second;
      for (std::size_t k = bi; k <= bj; ++k) first.push_back(loop[k % n]);
      for (std::size_t k = bj; k <= bi + n; ++k) second.push_back(loop[k % n]);
      split(first);
      split(second);
      return;
    }
    Point3 centre{0, 0, 0};
    for (Index v : loop) centre = add(centre, positions_[v]);
    positions_.push_back(scale(centre, 1.0 / double(n)));
    const Index c = Index(positions_.size() - 1);
    for (std::size_t k = 0; k < n; k += 2) emit({c, loop[k], loop[(k + 1) % n], loop[(k + 2) % n]});
  }

  // Every corner turns the same way as the quad, by more than about 6 degrees.
  bool well_shaped(const Polygon& quad) const {
    Vector3 normal{0, 0, 0};
    for (std::size_t k = 0; k < 4; ++k) normal = add(normal, cross(positions_[quad[k]], positions_[quad[(k + 1) % 4]]));
    const double length = norm(normal);
    if (!(length > 0)) return false;
    for (std::size_t k = 0; k < 4; ++k) {
      const Point3& p = positions_[quad[k]];
      const Vector3 to_next = sub(positions_[quad[(k + 1) % 4]], p), to_previous = sub(positions_[quad[(k + 3) % 4]], p);
      const double sine = dot(cross(to_next, to_previous), normal) / (length * norm(to_next) * norm(to_previous));
      if (!(sine > 0.1)) return false;
    }
    return true;
  }

  static constexpr double kFlatPenalty = 1e30;
  std::vector<Polygon>& faces_;
  std::vector<Point3>& positions_;
  std::vector<std::vector<Index>> vertex_faces_;
  std::unordered_map<std::uint64_t, std::vector<EdgeUse>> edges_;
};

// Connected groups (across edges) of the marked faces.
std::vector<std::vector<Index>> patches_of(const std::vector<Polygon>& faces, const std::vector<char>& marked) {
  std::unordered_map<std::uint64_t, std::vector<Index>> by_edge;
  for (std::size_t f = 0; f < faces.size(); ++f)
    if (marked[f])
      for (std::size_t i = 0; i < faces[f].size(); ++i)
        by_edge[edge_key(faces[f][i], faces[f][(i + 1) % faces[f].size()])].push_back(Index(f));
  std::vector<Index> group(faces.size(), -1);
  std::vector<std::vector<Index>> groups;
  for (std::size_t s = 0; s < faces.size(); ++s) {
    if (!marked[s] || group[s] >= 0) continue;
    groups.emplace_back();
    std::vector<Index> stack{Index(s)};
    group[s] = Index(groups.size() - 1);
    while (!stack.empty()) {
      const Index f = stack.back();
      stack.pop_back();
      groups.back().push_back(f);
      for (std::size_t i = 0; i < faces[f].size(); ++i)
        for (Index g : by_edge[edge_key(faces[f][i], faces[f][(i + 1) % faces[f].size()])])
          if (group[g] < 0) {
            group[g] = group[s];
            stack.push_back(g);
          }
    }
  }
  return groups;
}

// The tiling's holes as faces: each loop of boundary edges, walked against
// the faces around it (so it is oriented like them). Loops through a vertex
// with two boundary edges leaving it are not followed.
std::vector<Polygon> holes(const std::vector<Polygon>& faces) {
  std::unordered_map<std::uint64_t, int> uses;
  for (const auto& f : faces)
    for (std::size_t i = 0; i < f.size(); ++i) ++uses[edge_key(f[i], f[(i + 1) % f.size()])];
  std::unordered_map<Index, Index> next;  // reversed boundary half-edges
  std::unordered_set<Index> branching;
  for (const auto& f : faces)
    for (std::size_t i = 0; i < f.size(); ++i) {
      const Index a = f[i], b = f[(i + 1) % f.size()];
      if (uses[edge_key(a, b)] != 1) continue;
      if (next.count(b)) branching.insert(b);
      next[b] = a;
    }
  std::vector<Polygon> loops;
  std::unordered_set<Index> visited;
  for (const auto& [start, unused] : next) {
    if (visited.count(start)) continue;
    Polygon loop;
    bool simple = true;
    for (Index v = start; !visited.count(v); v = next.count(v) ? next.at(v) : start) {
      visited.insert(v);
      loop.push_back(v);
      simple = simple && !branching.count(v) && next.count(v);
    }
    if (simple && loop.size() >= 3 && next.at(loop.back()) == start) loops.push_back(std::move(loop));
  }
  return loops;
}

}  // namespace

Repair repair_non_quads(PolygonMesh& tiling, const InputTopology& input) {
  std::vector<Polygon> faces(tiling.face_count());
  for (std::size_t f = 0; f < faces.size(); ++f) faces[f].assign(tiling.face(f), tiling.face(f) + tiling.degree(f));
  Repair r;
  for (const auto& f : faces) r.bad_faces += !simple_quad(f);
  // On a closed input every hole of the tiling is a defect (a face the
  // contouring dropped): it joins the repair as one more bad face.
  const std::size_t real_faces = faces.size();
  if (input.closed)
    for (Polygon& hole : holes(faces)) {
      faces.push_back(std::move(hole));
      ++r.holes;
    }
  if (r.bad_faces == 0 && r.holes == 0) return r;
  r.slits = drop_slits(faces);
  for (auto& f : faces)
    if (f.size() < 3) f.clear();  // nothing left of it (indices stay: the holes follow the real faces)

  // The tiling's Euler characteristic, holes counted as faces: a fold can
  // make a face wrap around a vertex (a patch that is not a disk); refilling
  // such a patch with a disk is allowed when it brings the tiling's
  // characteristic towards the input's.
  long euler = 0;
  {
    std::unordered_set<std::uint64_t> edges;
    std::unordered_set<Index> corners;
    for (const auto& f : faces)
      for (std::size_t i = 0; i < f.size(); ++i) {
        corners.insert(f[i]);
        edges.insert(edge_key(f[i], f[(i + 1) % f.size()]));
      }
    euler = long(corners.size()) - long(edges.size()) + long(std::count_if(faces.begin(), faces.end(), [](const Polygon& f) { return f.size() >= 3; }));
  }
  auto refill_helps = [&](long patch_euler) {
    if (patch_euler == 1) return true;
    return input.euler && std::abs(euler + 1 - patch_euler - *input.euler) < std::abs(euler - *input.euler);
  };

  std::vector<Point3> positions = tiling.positions;
  Patcher patcher(faces, positions);
  std::vector<char> marked(faces.size(), 0);
  auto is_hole = [&](std::size_t f) { return f >= real_faces && f < real_faces + r.holes; };
  for (std::size_t f = 0; f < faces.size(); ++f) marked[f] = !faces[f].empty() && (is_hole(f) || !simple_quad(faces[f]));
  // Grow the patches until each can be refilled: a disk (or a patch whose
  // refill mends the topology) with an even boundary. A few rings suffice for
  // the handful of folds a tiling has; a patch that reaches kMaxPatchFaces
  // stops growing and is left as it is.
  constexpr int kRounds = 32;
  constexpr std::size_t kMaxPatchFaces = 200;
  std::vector<std::vector<Index>> patches;
  std::vector<Boundary> boundaries;
  for (int round = 0; round < kRounds; ++round) {
    patches = patches_of(faces, marked);
    boundaries.assign(patches.size(), {});
    bool grown = false;
    std::vector<std::size_t> odd;
    for (std::size_t p = 0; p < patches.size(); ++p) {
      boundaries[p] = patcher.boundary(patches[p]);
      if (boundaries[p].loop.empty() || !refill_helps(boundaries[p].euler)) {
        if (patches[p].size() >= kMaxPatchFaces) continue;
        for (Index f : patcher.ring(patches[p])) grown |= !marked[f], marked[f] = 1;
      } else if (boundaries[p].loop.size() % 2 == 1) {
        odd.push_back(p);
      }
    }
    if (grown) continue;
    if (odd.size() < 2) break;
    // Join the first odd patch to the nearest other one.
    std::vector<char> target(faces.size(), 0);
    for (std::size_t k = 1; k < odd.size(); ++k)
      for (Index f : patches[odd[k]]) target[f] = 1;
    const std::vector<Index> between = patcher.path(patches[odd[0]], target);
    if (between.empty()) break;
    for (Index f : between) marked[f] = 1;
  }
  for (std::size_t p = 0; p < patches.size(); ++p) {
    const Boundary& b = boundaries[p];
    if (patches[p].size() > kMaxPatchFaces || b.loop.size() < 4 || b.loop.size() % 2 == 1 || !refill_helps(b.euler)) {
      // A patch that cannot be refilled whole, or should not be (many bad
      // faces side by side: a whole region would become one coarse fan):
      // its faces that are simple polygons of even degree are split on
      // their own, the others are left.
      for (Index f : patches[p]) {
        if (is_hole(std::size_t(f)) || simple_quad(faces[f])) continue;
        if (faces[f].size() % 2 == 1 || !simple_polygon(faces[f])) {
          ++r.unrepaired;
          continue;
        }
        const Polygon loop = faces[f];
        patcher.refill({f}, loop);
        ++r.patches;
      }
      continue;
    }
    euler += 1 - b.euler;
    patcher.refill(patches[p], b.loop);
    ++r.patches;
  }
  // Holes not refilled (a refill empties its faces) stay holes.
  for (std::size_t f = real_faces; f < real_faces + r.holes; ++f)
    if (!faces[f].empty()) {
      faces[f].clear();
      ++r.holes_left;
    }

  tiling = polygon_mesh_from_faces(positions, faces);  // without the vertices no face uses any more
  return r;
}

}  // namespace varimesh::quadrangulate
