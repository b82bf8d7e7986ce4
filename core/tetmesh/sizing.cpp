#include "tetmesh/sizing.h"

#include <algorithm>
#include <limits>

#include "mesh/vector_math.h"
#include "tetmesh/domain.h"

namespace varimesh::tetmesh {

double smallest_size(double size, const SizingOptions& options) {
  double smallest = size;
  if (options.feature_size > 0) smallest = std::min(smallest, options.feature_size);
  for (double s : options.vertex_sizes) smallest = std::min(smallest, s);
  return smallest;
}

SizingField::SizingField(double size, const SizingOptions& options, const Domain& domain)
    : size_(size), smallest_(smallest_size(size, options)), options_(options), domain_(domain) {}

double SizingField::operator()(const Point3& p) const {
  double size = size_;
  if (options_.feature_size > 0) {
    double distance = std::numeric_limits<double>::infinity();
    if (Domain::CreaseHit hit = domain_.closest_crease(p); hit.crease >= 0) distance = norm(sub(hit.point, p));
    for (Index v : domain_.features().feature_vertices) distance = std::min(distance, norm(sub(domain_.surface().positions[v], p)));
    if (std::isfinite(distance)) size = std::min(size, options_.feature_size + options_.growth * distance);
  }
  if (!options_.vertex_sizes.empty()) {
    const SurfaceHit hit = domain_.closest_on_surface(p);
    const auto& t = domain_.surface().triangles[std::size_t(hit.face)];
    const auto& x = domain_.surface().positions;
    // Barycentric weights by sub-triangle areas.
    const double total = norm(cross(sub(x[t[1]], x[t[0]]), sub(x[t[2]], x[t[0]])));
    double value = 0;
    for (int k = 0; k < 3; ++k) {
      const double area = norm(cross(sub(x[t[(k + 1) % 3]], hit.point), sub(x[t[(k + 2) % 3]], hit.point)));
      value += (total > 0 ? area / total : 1.0 / 3) * options_.vertex_sizes[std::size_t(t[k])];
    }
    size = std::min(size, std::max(value, smallest_));
  }
  return size;
}

}  // namespace varimesh::tetmesh
