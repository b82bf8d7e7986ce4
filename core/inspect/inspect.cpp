#include "inspect/inspect.h"

namespace varimesh {

InspectReport inspect(const Geometry& geometry, const InspectOptions& options, Progress& progress) {
  InspectReport report;
  progress.report("validate", 0.0);
  report.validation = validate(geometry.surface, options.max_findings);
  progress.check_cancelled();

  progress.report("statistics", 0.2);
  StatisticsOptions statistics_options;
  // Self-intersection tests on a non-manifold soup are still well defined, but
  // a point set has no faces to test.
  statistics_options.self_intersections = options.self_intersections && !geometry.is_point_set();
  report.surface = surface_statistics(geometry.surface, statistics_options, progress);

  if (geometry.volume) {
    progress.report("volume statistics", 0.9);
    report.volume = tet_statistics(*geometry.volume, progress);
  }
  progress.report("done", 1.0);
  return report;
}

}  // namespace varimesh
