#pragma once
// Section 2.5.2.2, sizing: the longest edge allowed at a point. A constant,
// capped further by a field grown from the features (creases and feature
// vertices) and by per-vertex values on the input surface.
#include <vector>

#include "mesh/types.h"

namespace varimesh::tetmesh {

class Domain;

struct SizingOptions {
  // size(x) ≤ feature_size + growth · distance(x, features); 0 = no such bound.
  double feature_size = 0, growth = 0;
  // size(x) ≤ the value at the surface point nearest x, interpolated from
  // these per-input-vertex values; empty = no such bound.
  std::vector<double> vertex_sizes;
  bool empty() const { return !(feature_size > 0) && vertex_sizes.empty(); }
};

// The smallest size the field can give anywhere: `size`, or less where the
// options bound it.
double smallest_size(double size, const SizingOptions& options);

class SizingField {
 public:
  SizingField(double size, const SizingOptions& options, const Domain& domain);
  double operator()(const Point3& p) const;
  double smallest() const { return smallest_; }  // no point gets less
  double largest() const { return size_; }

 private:
  double size_, smallest_;
  const SizingOptions& options_;
  const Domain& domain_;
};

}  // namespace varimesh::tetmesh
