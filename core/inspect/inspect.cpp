#include "inspect/inspect.h"

namespace varimesh {

InspectReport inspect(const Geometry& geometry, const InspectOptions& options, Progress& progress) {
  InspectReport report;
  progress.report("validate", 0.0);
  report.validation = validate(geometry.surface, options.max_findings);
  progress.check_cancelled();

  StatisticsOptions statistics_options;
  statistics_options.self_intersections = options.self_intersections && !geometry.is_point_set();
  double surface_end = geometry.volume ? 0.7 : 1.0;
  ProgressRange surface_progress(progress, 0.1, surface_end);
  report.surface = surface_statistics(geometry.surface, statistics_options, surface_progress);

  if (geometry.volume) {
    ProgressRange volume_progress(progress, surface_end, 1.0);
    report.volume = tet_statistics(*geometry.volume, volume_progress);
  }
  progress.report("done", 1.0);
  return report;
}

}  // namespace varimesh
