#pragma once
// JSON views of the core statistics, shared by every job kind.
#include <nlohmann/json.hpp>

#include "mesh/statistics.h"
#include "mesh/validate.h"

namespace varimesh::jobs {

nlohmann::json to_json(const Histogram& histogram);
nlohmann::json to_json(const SurfaceStatistics& statistics);
nlohmann::json to_json(const TetStatistics& statistics);
nlohmann::json to_json(const ValidationReport& report);

}  // namespace varimesh::jobs
