#include "reconstruct/neighbours.h"

#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Search_traits_adapter.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/property_map.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <cmath>
#include <functional>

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

double average_spacing(const std::vector<Point3>& points, int neighbours) {
  const std::size_t n = points.size();
  if (n < 2) return 0;
  const int k = std::max(1, std::min<int>(neighbours, int(n) - 1));
  PointTree index(points);
  double sum = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, n, 1024), 0.0,
      [&](const tbb::blocked_range<std::size_t>& range, double partial) {
        for (std::size_t i = range.begin(); i != range.end(); ++i) {
          Search search(index.tree, index.points[i], unsigned(k + 1), 0, true, Search::Distance(index.map));
          double distances = 0;
          for (auto it = search.begin(); it != search.end(); ++it)
            if (it->first != i) distances += std::sqrt(it->second);
          partial += distances / k;
        }
        return partial;
      },
      std::plus<double>());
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
