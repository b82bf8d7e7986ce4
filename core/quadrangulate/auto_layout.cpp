#include "quadrangulate/auto_layout.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <functional>
#include <tuple>
#include <unordered_map>

#include "approximate/partition.h"
#include "common/error.h"
#include "mesh/adjacency.h"
#include "mesh/subdivide.h"
#include "mesh/vector_math.h"
#include "quadrangulate/vertex_paths.h"

namespace varimesh::quadrangulate {
namespace {

constexpr Index kBorder = -1;  // the "region" beyond a mesh boundary

std::uint64_t undirected(Index a, Index b) { return (std::uint64_t(std::min(a, b)) << 32) | std::uint64_t(std::max(a, b)); }

std::vector<Index> partition_labels(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, std::size_t regions,
                                    Progress& progress) {
  namespace va = varimesh::approximate;
  va::FaceGeometry faces = va::face_geometry(mesh);
  std::vector<Index> component;
  std::size_t components = face_components(adjacency, component);
  va::PartitionOptions options;
  options.proxies = std::clamp(regions, components, mesh.triangles.size());
  options.max_iterations = 20;
  return va::partition_mesh(faces, adjacency, component, components, bounding_box_diagonal(mesh.positions), options,
                            progress)
      .face_label;
}

// One arc of region borders between two corners, and where it lies.
struct Arc {
  std::vector<Index> path;   // mesh vertices, corner to corner
  std::vector<Index> sides;  // the regions it borders (one on a mesh boundary)
  Index middle = -1;         // where the spokes of both sides end
};

// What one pass over a labelling found.
struct Pass {
  // SplitRegions: some regions are not disks (`regions_to_split`).
  enum class Outcome { Layout, SplitEdges, Subdivide, SplitRegions } outcome = Outcome::Layout;
  std::vector<std::array<Index, 2>> splits;
  std::vector<Index> regions_to_split;
  SingularityGraphSpec graph;
};

// Vertex-disjoint paths from `source` to each of `targets` (in their order)
// through vertices `allowed` accepts, by unit-capacity max flow on the
// vertex-split graph (shortest augmenting paths). Empty when they do not exist.
std::vector<std::vector<Index>> disjoint_paths(Index source, const std::vector<Index>& targets,
                                               const std::function<bool(Index)>& allowed,
                                               const std::vector<std::vector<Index>>& around) {
  struct Edge {
    int to, capacity, reverse;
  };
  std::unordered_map<Index, int> node;  // vertex -> its "in" node; "out" is in + 1
  std::vector<Index> vertex_of;
  std::vector<char> is_target;
  auto node_of = [&](Index v) {
    auto [it, fresh] = node.try_emplace(v, int(vertex_of.size()) * 2);
    if (fresh) vertex_of.push_back(v);
    return it->second;
  };
  // Collect the reachable allowed vertices.
  std::vector<Index> stack{source};
  node_of(source);
  std::unordered_map<Index, bool> target_set;
  for (Index t : targets) target_set[t] = true;
  while (!stack.empty()) {
    Index v = stack.back();
    stack.pop_back();
    if (target_set.count(v)) continue;  // targets end paths
    for (Index w : around[v])
      if ((allowed(w) || target_set.count(w)) && !node.count(w)) {
        node_of(w);
        stack.push_back(w);
      }
  }
  for (Index t : targets)
    if (!node.count(t)) return {};
  const int sink = int(vertex_of.size()) * 2;
  std::vector<std::vector<Edge>> graph(std::size_t(sink) + 1);
  auto add = [&](int a, int b) {
    graph[a].push_back({b, 1, int(graph[b].size())});
    graph[b].push_back({a, 0, int(graph[a].size()) - 1});
  };
  for (std::size_t i = 0; i < vertex_of.size(); ++i) {
    Index v = vertex_of[i];
    int in = int(2 * i), out = in + 1;
    if (v != source) add(in, out);
    if (target_set.count(v)) {
      add(out, sink);
      continue;
    }
    for (Index w : around[v])
      if (auto it = node.find(w); it != node.end() && w != source) add(out, it->second);
  }
  const int start = node.at(source) + 1;
  for (std::size_t found = 0; found < targets.size(); ++found) {
    std::vector<std::pair<int, int>> parent(graph.size(), {-1, -1});  // node, edge index
    std::vector<int> queue{start};
    parent[start] = {start, -1};
    for (std::size_t head = 0; head < queue.size() && parent[sink].first < 0; ++head) {
      int a = queue[head];
      for (std::size_t e = 0; e < graph[a].size(); ++e) {
        const Edge& edge = graph[a][e];
        if (edge.capacity > 0 && parent[edge.to].first < 0) {
          parent[edge.to] = {a, int(e)};
          queue.push_back(edge.to);
        }
      }
    }
    if (parent[sink].first < 0) return {};
    for (int b = sink; b != start;) {
      auto [a, e] = parent[b];
      graph[a][e].capacity -= 1;
      graph[b][graph[a][e].reverse].capacity += 1;
      b = a;
    }
  }
  // Read the paths off the saturated edges.
  std::unordered_map<Index, std::vector<Index>> path_to;
  for (const Edge& first : graph[start]) {
    if (first.capacity != 0 || first.to == sink || first.to % 2 == 1) continue;
    std::vector<Index> path{source};
    int at = first.to;  // an "in" node
    while (true) {
      Index v = vertex_of[at / 2];
      path.push_back(v);
      if (target_set.count(v)) break;
      int out = at + 1, next = -1;
      for (const Edge& e : graph[out])
        if (e.capacity == 0 && e.to != out - 1 && e.to % 2 == 0 && e.to != sink && graph[e.to].size() > 0) {
          // a saturated forward edge (forward edges start with capacity 1)
          bool forward = false;
          for (const Edge& back : graph[e.to])
            if (back.to == out && back.capacity == 1) forward = true;
          if (forward) {
            next = e.to;
            break;
          }
        }
      if (next < 0) return {};
      at = next;
    }
    path_to[path.back()] = std::move(path);
  }
  std::vector<std::vector<Index>> paths;
  for (Index t : targets) {
    auto it = path_to.find(t);
    if (it == path_to.end()) return {};
    paths.push_back(std::move(it->second));
  }
  return paths;
}

class RegionLayout {
 public:
  RegionLayout(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const std::vector<Index>& label)
      : mesh_(mesh), adjacency_(adjacency), label_(label), regions_(1 + *std::max_element(label.begin(), label.end())) {}

  Pass run() {
    Pass pass;
    find_loops();
    for (Index r = 0; r < regions_; ++r)
      if (loops_of_region_[r].size() != 1) pass.regions_to_split.push_back(r);  // an annulus, or no border at all
    if (!pass.regions_to_split.empty()) {
      pass.outcome = Pass::Outcome::SplitRegions;
      return pass;
    }
    find_corners();
    split_loops_into_arcs();
    for (const Arc& arc : arcs_)
      if (arc.path.size() == 2) pass.splits.push_back({arc.path[0], arc.path[1]});
    if (!pass.splits.empty()) {
      pass.outcome = Pass::Outcome::SplitEdges;
      return pass;
    }
    find_insides();
    if (!place_middles() || !place_spokes(pass.splits)) {
      pass.outcome = pass.splits.empty() ? Pass::Outcome::Subdivide : Pass::Outcome::SplitEdges;
      return pass;
    }
    pass.graph = graph();
    return pass;
  }

 private:
  // Border half-edges (t, i) of each region, chained into loops: from a -> b
  // the next one leaves b, turning around b inside the region.
  void find_loops() {
    const std::size_t triangles = mesh_.triangles.size();
    auto on_border = [&](Index t, int i) {
      Index u = adjacency_.neighbor[t][i];
      return u < 0 || label_[u] != label_[t];
    };
    std::vector<char> visited(3 * triangles, 0);
    loops_of_region_.assign(std::size_t(regions_), {});
    for (std::size_t t0 = 0; t0 < triangles; ++t0)
      for (int i0 = 0; i0 < 3; ++i0) {
        if (!on_border(Index(t0), i0) || visited[3 * t0 + i0]) continue;
        std::vector<Index> loop;
        Index t = Index(t0);
        int i = i0;
        while (!visited[3 * t + i]) {
          visited[3 * t + i] = 1;
          loop.push_back(mesh_.triangles[t][i]);
          std::tie(t, i) = next_around_end(mesh_, adjacency_, t, i, on_border);
        }
        loops_of_region_[label_[t0]].push_back(loops_.size());
        region_of_loop_.push_back(label_[t0]);
        loops_.push_back(std::move(loop));
      }
  }

  // Corners: vertices where three or more regions (the border counting as
  // one) meet; loops with fewer than three get more, evenly spaced, so every
  // region has at least three arcs.
  void find_corners() {
    corner_.assign(mesh_.positions.size(), false);
    for (std::size_t v = 0; v < mesh_.positions.size(); ++v) {
      std::vector<Index> around;
      for (Index k = adjacency_.vertex_start[v]; k < adjacency_.vertex_start[v + 1]; ++k) {
        Index t = adjacency_.vertex_faces[k];
        around.push_back(label_[t]);
        for (int i = 0; i < 3; ++i)
          if (adjacency_.neighbor[t][i] < 0 && (mesh_.triangles[t][i] == Index(v) || mesh_.triangles[t][(i + 1) % 3] == Index(v)))
            around.push_back(kBorder);
      }
      std::sort(around.begin(), around.end());
      corner_[v] = std::unique(around.begin(), around.end()) - around.begin() >= 3;
    }
    for (const auto& loop : loops_) {
      std::vector<std::size_t> at;
      for (std::size_t i = 0; i < loop.size(); ++i)
        if (corner_[loop[i]]) at.push_back(i);
      if (at.size() >= 3) continue;
      std::size_t start = at.empty() ? 0 : at.front(), n = loop.size();
      for (std::size_t step = 0; step < 3; ++step) corner_[loop[(start + step * n / 3) % n]] = true;
    }
  }

  void split_loops_into_arcs() {
    std::unordered_map<std::uint64_t, std::size_t> arc_of;  // by its first and last mesh edge
    arcs_of_loop_.assign(loops_.size(), {});
    for (std::size_t l = 0; l < loops_.size(); ++l) {
      const auto& loop = loops_[l];
      std::size_t first = 0;
      while (!corner_[loop[first]]) ++first;
      const std::size_t n = loop.size();
      for (std::size_t i = first; i < first + n;) {
        std::vector<Index> path{loop[i % n]};
        do path.push_back(loop[++i % n]);
        while (!corner_[path.back()]);
        std::uint64_t key = std::min(undirected(path[0], path[1]), undirected(path[path.size() - 2], path.back()));
        auto [it, fresh] = arc_of.try_emplace(key, arcs_.size());
        if (fresh) arcs_.push_back({path, {}, -1});
        arcs_[it->second].sides.push_back(region_of_loop_[l]);
        arcs_of_loop_[l].push_back(it->second);
      }
    }
  }

  // Vertices inside a region (every face around them in it, on no border):
  // their region, else -1.
  void find_insides() {
    const std::size_t n = mesh_.positions.size();
    inside_.assign(n, -2);
    for (std::size_t v = 0; v < n; ++v)
      for (Index k = adjacency_.vertex_start[v]; k < adjacency_.vertex_start[v + 1]; ++k) {
        Index r = label_[adjacency_.vertex_faces[k]];
        inside_[v] = inside_[v] == -2 || inside_[v] == r ? r : -1;
      }
    for (const auto& loop : loops_)
      for (Index v : loop) inside_[v] = -1;
    around_ = vertex_neighbours(mesh_);
  }

  // The middle of each arc: the vertex nearest half its length from which
  // the inside of every region it borders is one edge away. False when an
  // arc has none (the mesh is too coarse there).
  bool place_middles() {
    for (Arc& arc : arcs_) {
      const auto& path = arc.path;
      std::vector<double> length(path.size(), 0.0);
      for (std::size_t k = 1; k < path.size(); ++k)
        length[k] = length[k - 1] + norm(sub(mesh_.positions[path[k]], mesh_.positions[path[k - 1]]));
      double best = INFINITY;
      for (std::size_t k = 1; k + 1 < path.size(); ++k) {
        bool reaches_all = true;
        for (Index side : arc.sides)
          reaches_all = reaches_all && std::any_of(around_[path[k]].begin(), around_[path[k]].end(),
                                                   [&](Index w) { return inside_[w] == side; });
        double off = std::abs(length[k] - length.back() / 2);
        if (reaches_all && off < best) {
          best = off;
          arc.middle = path[k];
        }
      }
      if (arc.middle < 0) return false;
    }
    return true;
  }

  // A centre inside each region, farthest from its border, and a path from
  // it to the middle of each of its arcs through the region's inside. False
  // when a region has no inside vertex, or when the paths do not fit: then
  // `splits` holds the edges around the centres that ran out of room.
  bool place_spokes(std::vector<std::array<Index, 2>>& splits) {
    const auto& region_of = inside_;
    const auto& around = around_;
    centre_.assign(std::size_t(regions_), -1);
    spokes_.assign(std::size_t(regions_), {});
    ShortestPaths search(mesh_, around);
    for (Index r = 0; r < regions_; ++r) {
      const auto& loop = loops_[loops_of_region_[r][0]];
      // The centre: farthest from the border, over the region's inside.
      Index centre = -1;
      for (Index v : search.search(loop, [&](Index, Index w) { return region_of[w] == r; }))
        if (region_of[v] == r && (centre < 0 || search.distance(v) > search.distance(centre))) centre = v;
      if (centre < 0) return false;
      centre_[r] = centre;
      // Spokes: vertex-disjoint paths from the centre to the arcs' middles.
      std::vector<Index> targets;
      for (std::size_t arc : arcs_of_loop_[loops_of_region_[r][0]]) targets.push_back(arcs_[arc].middle);
      spokes_[r] = disjoint_paths(centre, targets, [&](Index w) { return region_of[w] == r; }, around);
      if (spokes_[r].empty()) {
        // Too few neighbours around the centre for all spokes: splitting the
        // edges opposite it doubles them. (Unreachable middles were excluded
        // by place_middles.)
        for (Index k = adjacency_.vertex_start[centre]; k < adjacency_.vertex_start[centre + 1]; ++k) {
          const auto& t = mesh_.triangles[adjacency_.vertex_faces[k]];
          int at = t[0] == centre ? 0 : t[1] == centre ? 1 : 2;
          Index a = t[(at + 1) % 3], b = t[(at + 2) % 3];
          splits.push_back({std::min(a, b), std::max(a, b)});
        }
        if (around[centre].size() >= 2 * targets.size()) {  // enough neighbours: the region is too thin
          splits.clear();
          return false;
        }
      }
    }
    return splits.empty();
  }

  SingularityGraphSpec graph() const {
    SingularityGraphSpec g;
    std::unordered_map<Index, Index> meta;
    auto meta_vertex = [&](Index v) {
      auto [it, fresh] = meta.try_emplace(v, Index(g.meta_vertices.size()));
      if (fresh) g.meta_vertices.push_back(v);
      return it->second;
    };
    auto add_edge = [&](std::vector<Index> path) {
      MetaEdgeSpec e;
      e.from = meta_vertex(path.front());
      e.to = meta_vertex(path.back());
      e.path = std::move(path);
      g.meta_edges.push_back(std::move(e));
    };
    for (const Arc& arc : arcs_) {
      auto middle = std::find(arc.path.begin(), arc.path.end(), arc.middle);
      add_edge(std::vector<Index>(arc.path.begin(), middle + 1));
      add_edge(std::vector<Index>(middle, arc.path.end()));
    }
    for (const auto& spokes : spokes_)
      for (const auto& spoke : spokes) add_edge(spoke);
    return g;
  }

  const TriangleMesh& mesh_;
  const TriangleAdjacency& adjacency_;
  const std::vector<Index>& label_;
  const Index regions_;
  std::vector<std::vector<Index>> loops_;                // border vertices of each loop, in order
  std::vector<std::vector<std::size_t>> loops_of_region_;
  std::vector<Index> region_of_loop_;
  std::vector<Index> inside_;                    // see find_insides
  std::vector<std::vector<Index>> around_;       // vertex neighbours
  std::vector<bool> corner_;
  std::vector<Arc> arcs_;
  std::vector<std::vector<std::size_t>> arcs_of_loop_;   // in loop order
  std::vector<Index> centre_;
  std::vector<std::vector<std::vector<Index>>> spokes_;  // per region, in loop order
};

}  // namespace

// Cuts each listed region in two by the plane through its centroid across
// its longest extent, each connected piece becoming a region of its own.
void split_regions(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const std::vector<Index>& regions,
                   std::vector<Index>& label) {
  Index next = 1 + *std::max_element(label.begin(), label.end());
  for (Index r : regions) {
    std::vector<Index> faces;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    auto centroid = [&](Index f) {
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (Index v : mesh.triangles[f]) c += Eigen::Vector3d(mesh.positions[v][0], mesh.positions[v][1], mesh.positions[v][2]);
      return Eigen::Vector3d(c / 3);
    };
    for (std::size_t f = 0; f < label.size(); ++f)
      if (label[f] == r) {
        faces.push_back(Index(f));
        mean += centroid(Index(f));
      }
    if (faces.size() < 2) continue;
    mean /= double(faces.size());
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
    for (Index f : faces) covariance += (centroid(f) - mean) * (centroid(f) - mean).transpose();
    Eigen::Vector3d axis = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(covariance).eigenvectors().col(2);
    for (Index f : faces)
      if ((centroid(f) - mean).dot(axis) > 0) label[f] = -2;  // the far side, relabelled below
    // Each connected piece of either side is a region.
    std::vector<char> seen(label.size(), 0);
    bool first = true;
    for (Index seed : faces) {
      if (seen[seed]) continue;
      Index side = label[seed], piece = first ? r : next++;
      first = false;
      std::vector<Index> stack{seed};
      seen[seed] = 1;
      while (!stack.empty()) {
        Index f = stack.back();
        stack.pop_back();
        label[f] = piece;
        for (Index g : adjacency.neighbor[f])
          if (g >= 0 && !seen[g] && label[g] == side) {
            seen[g] = 1;
            stack.push_back(g);
          }
      }
    }
  }
}

AutoLayout automatic_layout(const TriangleMesh& mesh, std::size_t regions, Progress& progress) {
  AutoLayout layout;
  layout.mesh = mesh;
  layout.mesh.face_labels.clear();
  const std::size_t wanted = std::max<std::size_t>(1, regions);
  int subdivisions = 0;
  // Room for spokes: a few hundred triangles per region.
  constexpr std::size_t kTrianglesPerRegion = 150;
  while (layout.mesh.triangles.size() < kTrianglesPerRegion * wanted && subdivisions < 3) {
    layout.mesh = subdivide_midpoints(layout.mesh);
    ++subdivisions;
    ++layout.refinements;
  }
  for (int round = 0; round < 24; ++round) {
    progress.check_cancelled();
    TriangleAdjacency adjacency = build_adjacency(layout.mesh);
    if (layout.mesh.face_labels.empty()) {
      ProgressRange partition_progress(progress, 0.0, 0.5);
      layout.mesh.face_labels = partition_labels(layout.mesh, adjacency, wanted, partition_progress);
    }
    Pass pass = RegionLayout(layout.mesh, adjacency, layout.mesh.face_labels).run();
    switch (pass.outcome) {
      case Pass::Outcome::Layout:
        layout.regions = std::size_t(1 + *std::max_element(layout.mesh.face_labels.begin(), layout.mesh.face_labels.end()));
        layout.graph = std::move(pass.graph);
        layout.mesh.face_labels.clear();
        return layout;
      case Pass::Outcome::SplitEdges:
        if (layout.mesh.triangles.size() + 2 * pass.splits.size() > 16 * mesh.triangles.size()) {
          round = 24;
          break;
        }
        layout.mesh = split_edges(layout.mesh, pass.splits);
        ++layout.refinements;
        break;
      case Pass::Outcome::Subdivide:
        // Give up rather than grow without bound: at most 16 times the input.
        if (++subdivisions > 2 || layout.mesh.triangles.size() * 4 > 16 * mesh.triangles.size()) {
          round = 24;
          break;
        }
        layout.mesh = subdivide_midpoints(layout.mesh);
        ++layout.refinements;
        break;
      case Pass::Outcome::SplitRegions:
        split_regions(layout.mesh, adjacency, pass.regions_to_split, layout.mesh.face_labels);
        break;
    }
  }
  throw InputError("no_layout", "no automatic patch layout was found for this mesh (regions without an inside, or "
                                "whose spokes do not fit)",
                   at_field("input"));
}

}  // namespace varimesh::quadrangulate
