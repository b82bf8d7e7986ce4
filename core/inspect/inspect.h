#pragma once
// Job kind `inspect`: validation and quality statistics of any supported input.
#include <optional>

#include "common/progress.h"
#include "mesh/io.h"
#include "mesh/statistics.h"
#include "mesh/validate.h"

namespace varimesh {

struct InspectOptions {
  bool self_intersections = true;
  std::size_t max_findings = 20;
};

struct InspectReport {
  SurfaceStatistics surface;            // of the surface (the boundary, for volumes)
  ValidationReport validation;          // of the surface
  std::optional<TetStatistics> volume;  // for tetrahedral inputs
};

InspectReport inspect(const Geometry& geometry, const InspectOptions& options, Progress& progress);

}  // namespace varimesh
