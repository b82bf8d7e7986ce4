#include "reconstruct/neighbours.h"

#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Search_traits_adapter.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/property_map.h>
#include <tbb/parallel_for.h>

#include <cmath>

#include "mesh/vector_math.h"

namespace varimesh::reconstruct {
namespace {

using Kernel = CGAL::Simple_cartesian<double>;
using CgalPoint = Kernel::Point_3;
using PointMap = CGAL::Pointer_property_map<CgalPoint>::type;
using Traits = CGAL::Search_traits_adapter<std::size_t, PointMap, CGAL::Search_traits_3<Kernel>>;
using Search = CGAL::Orthogonal_k_neighbor_search<Traits>;
using Tree = Search::Tree;

struct PointTree {
  std::vector<CgalPoint> points;
  std::vector<std::size_t> ids;
  PointMap map;
  Tree tree;

  explicit PointTree(const std::vector<Point3>& positions)
      : points(to_cgal(positions)), ids(identity(positions.size())), map(points.data()),
        tree(ids.begin(), ids.end(), Tree::Splitter(), Traits(map)) {
    tree.build();
  }
  static std::vector<CgalPoint> to_cgal(const std::vector<Point3>& positions) {
    std::vector<CgalPoint> out;
    out.reserve(positions.size());
    for (const auto& p : positions) out.emplace_back(p[0], p[1], p[2]);
    return out;
  }
  static std::vector<std::size_t> identity(std::size_t n) {
    std::vector<std::size_t> out(n);
    for (std::size_t i = 0; i < n; ++i) out[i] = i;
    return out;
  }
};

}  // namespace

void for_each_nearest(const std::vector<Point3>& points, int k,
                      const std::function<void(std::size_t, const std::vector<std::size_t>&)>& visit) {
  const std::size_t n = points.size();
  k = std::min<int>(k, int(n) - 1);
  if (k < 1) return;
  PointTree index(points);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 256), [&](const tbb::blocked_range<std::size_t>& range) {
    std::vector<std::size_t> nearest;
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      // k + 1: the point itself comes first.
      Search search(index.tree, index.points[i], unsigned(k + 1), 0, true, Search::Distance(index.map));
      nearest.clear();
      for (auto it = search.begin(); it != search.end(); ++it)
        if (it->first != i) nearest.push_back(it->first);
      visit(i, nearest);
    }
  });
}

double average_spacing(const std::vector<Point3>& points, int neighbours) {
  const std::size_t n = points.size();
  if (n < 2) return 0;
  std::vector<double> mean(n, 0.0);
  for_each_nearest(points, neighbours, [&](std::size_t i, const std::vector<std::size_t>& nearest) {
    for (std::size_t j : nearest) mean[i] += norm(sub(points[j], points[i]));
    mean[i] /= double(nearest.size());
  });
  double sum = 0;
  for (double d : mean) sum += d;
  return sum / double(n);
}

std::vector<double> nearest_distances(const std::vector<Point3>& points, const std::vector<Point3>& queries) {
  std::vector<double> out(queries.size(), 0.0);
  if (points.empty()) return out;
  PointTree index(points);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, queries.size(), 1024), [&](const tbb::blocked_range<std::size_t>& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      const Point3& q = queries[i];
      Search search(index.tree, CgalPoint(q[0], q[1], q[2]), 1, 0, true, Search::Distance(index.map));
      out[i] = std::sqrt(search.begin()->second);
    }
  });
  return out;
}

}  // namespace varimesh::reconstruct
