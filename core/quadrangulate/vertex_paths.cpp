#include "quadrangulate/vertex_paths.h"

#include <algorithm>
#include <cmath>
#include <queue>

#include "mesh/vector_math.h"

namespace varimesh::quadrangulate {

std::vector<std::vector<Index>> vertex_neighbours(const TriangleMesh& mesh) {
  std::vector<std::vector<Index>> around(mesh.positions.size());
  for (const auto& t : mesh.triangles)
    for (int i = 0; i < 3; ++i) {
      around[t[i]].push_back(t[(i + 1) % 3]);
      around[t[(i + 1) % 3]].push_back(t[i]);
    }
  for (auto& list : around) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
  }
  return around;
}

ShortestPaths::ShortestPaths(const TriangleMesh& mesh, const std::vector<std::vector<Index>>& neighbours)
    : mesh_(mesh), neighbours_(neighbours), distance_(mesh.positions.size(), INFINITY), previous_(mesh.positions.size(), -1) {}

const std::vector<Index>& ShortestPaths::search(const std::vector<Index>& sources,
                                                const std::function<bool(Index, Index)>& allowed, Index target) {
  for (Index v : reached_) {
    distance_[v] = INFINITY;
    previous_[v] = -1;
  }
  reached_.clear();
  using Item = std::pair<double, Index>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
  for (Index s : sources) {
    if (distance_[s] == 0) continue;
    distance_[s] = 0;
    reached_.push_back(s);
    queue.push({0.0, s});
  }
  while (!queue.empty()) {
    auto [d, v] = queue.top();
    queue.pop();
    if (d > distance_[v]) continue;
    if (v == target) break;
    for (Index w : neighbours_[v]) {
      if (!allowed(v, w)) continue;
      double nd = d + norm(sub(mesh_.positions[w], mesh_.positions[v]));
      if (nd < distance_[w]) {
        if (!std::isfinite(distance_[w])) reached_.push_back(w);
        distance_[w] = nd;
        previous_[w] = v;
        queue.push({nd, w});
      }
    }
  }
  return reached_;
}

bool ShortestPaths::reached(Index v) const { return std::isfinite(distance_[v]); }

std::vector<Index> ShortestPaths::path_to(Index v) const {
  std::vector<Index> path;
  for (; v != -1; v = previous_[v]) path.push_back(v);
  std::reverse(path.begin(), path.end());
  return path;
}

}  // namespace varimesh::quadrangulate
