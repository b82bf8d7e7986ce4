#include <chrono>
#include <thread>

#include "common/error.h"
#include "inspect/inspect.h"
#include "jobs/artifacts.h"
#include "jobs/kinds.h"
#include "jobs/registry.h"
#include "jobs/statistics_json.h"

namespace varimesh::jobs {
using nlohmann::json;

namespace {

InputDescription describe_input(std::string_view bytes, const std::string& format) {
  Geometry geometry = read_input(bytes, format);
  InputDescription d;
  d.format = std::string(format_name(geometry.source_format));
  d.geometry = geometry_kind(geometry);
  d.vertices = geometry.is_volume() ? geometry.volume->vertex_count() : geometry.surface.vertex_count();
  d.faces = geometry.is_volume() ? geometry.volume->tets.size() : geometry.surface.face_count();
  return d;
}

}  // namespace

JobKind inspect_kind() {
  JobKind kind;
  kind.name = "inspect";
  kind.summary = "Validation and quality statistics of a mesh, point set or tetrahedral mesh";
  kind.admit = [](const Input&, const json&) {};
  kind.run = [](const Input& input, const json& params, Progress& progress) {
    progress.report("read", 0.0);
    Geometry geometry = read_input(input.bytes, input.format);
    progress.check_cancelled();
    InspectOptions options;
    options.self_intersections = params.value("self_intersections", true);
    options.max_findings = params.value("max_findings", 20);
    InspectReport report = inspect(geometry, options, progress);

    Outcome outcome;
    outcome.statistics = {{"format", format_name(geometry.source_format)},
                          {"geometry", geometry_kind(geometry)},
                          {"surface", to_json(report.surface)},
                          {"validation", to_json(report.validation)}};
    if (report.volume) outcome.statistics["volume"] = to_json(*report.volume);
    progress.report("store", 0.99);
    outcome.artifacts.push_back(store_geometry("mesh", geometry));
    progress.report("done", 1.0);
    return outcome;
  };
  return kind;
}

// Waits `seconds`, reporting progress ten times a second: lets the service's
// tests hold a worker busy deterministically (cancel, restart, queue limits).
JobKind wait_kind() {
  JobKind kind;
  kind.name = "_wait";
  kind.summary = "Internal test kind: waits, polling cancellation";
  kind.admit = [](const Input&, const json&) {};
  kind.run = [](const Input& input, const json& params, Progress& progress) {
    double seconds = params.value("seconds", 1.0);
    auto start = std::chrono::steady_clock::now();
    for (int tick = 0;; ++tick) {
      double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (elapsed >= seconds) break;
      progress.report("waiting", elapsed / seconds, {{"tick", double(tick)}});
      progress.check_cancelled();
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    Outcome outcome;
    Geometry geometry = read_input(input.bytes, input.format);
    outcome.statistics = {{"waited_seconds", seconds}};
    outcome.artifacts.push_back(store_geometry("mesh", geometry));
    return outcome;
  };
  return kind;
}

void register_all(Registry& registry) {
  registry.describe_input = describe_input;
  registry.render = render;
  registry.formats_for = formats_for;
  registry.add(inspect_kind());
  registry.add(approximate_kind());
  registry.add(reconstruct_kind());
  registry.add(tetmesh_kind());
  registry.add(quadrangulate_kind());
}

void register_test_kinds(Registry& registry) { registry.add(wait_kind()); }

}  // namespace varimesh::jobs
