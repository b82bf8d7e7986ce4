#pragma once
// The registry of job kinds: all the service knows about geometry. A kind
// validates its inputs quickly at submission, runs on a worker thread with a
// progress sink, and returns statistics plus stored artifacts. Artifacts are
// kept in a lossless storage format and rendered to the requested download
// format on demand.
#include <functional>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "common/progress.h"

namespace varimesh::jobs {

struct Artifact {
  std::string name;            // "mesh", "points", "labels", ...
  std::string geometry;        // "points", "surface" or "volume"
  std::string storage_format;  // "ply" or "mesh"
  std::string bytes;
  bool polygons = false;       // faces of degree > 3, which Draco (triangles only) cannot carry
};

struct Outcome {
  nlohmann::json statistics = nlohmann::json::object();
  std::vector<Artifact> artifacts;
};

// An uploaded input: its bytes and the format it was stored as (sniffed at
// upload, or named by the uploader), so a job reads it the same way.
struct Input {
  std::string_view bytes;
  std::string format;
};

struct JobKind {
  std::string name;
  std::string summary;
  // Cheap checks at submission (params already validated against the schema
  // and defaults filled in). Throws InputError for a 422.
  std::function<void(const Input& input, const nlohmann::json& params)> admit;
  // The work. Throws InputError (the input cannot be processed), Cancelled, or
  // any std::exception (an internal failure).
  std::function<Outcome(const Input& input, const nlohmann::json& params, Progress& progress)> run;
};

// What an uploaded file holds, reported back on upload.
struct InputDescription {
  std::string format;    // sniffed or named format
  std::string geometry;  // "points", "surface" or "volume"
  std::size_t vertices = 0;
  std::size_t faces = 0;  // faces, or tetrahedra for volumes
};

struct RenderOptions {
  int position_quantization = 14;
  int normal_quantization = 10;
  int compression_level = 7;
};

class Registry {
 public:
  void add(JobKind kind) {
    std::string name = kind.name;
    kinds_[name] = std::make_shared<JobKind>(std::move(kind));
  }
  const JobKind* find(const std::string& name) const {
    auto it = kinds_.find(name);
    return it == kinds_.end() ? nullptr : it->second.get();
  }
  std::vector<std::string> names() const {
    std::vector<std::string> out;
    for (const auto& [name, kind] : kinds_) out.push_back(name);
    return out;
  }

  // Parses an upload; throws InputError naming the line/offset of the first problem.
  std::function<InputDescription(std::string_view bytes, const std::string& format)> describe_input;
  // Converts a stored artifact to a download format ("drc", "obj", ...). Throws
  // InputError("format_unsupported") when the format cannot hold the geometry.
  std::function<std::string(const Artifact& artifact, const std::string& format, const RenderOptions&)> render;
  // Download formats that can represent a geometry ("points"/"surface"/"volume").
  std::function<std::vector<std::string>(const std::string& geometry)> formats_for;

 private:
  std::map<std::string, std::shared_ptr<JobKind>> kinds_;
};

// Registers every job kind of varimesh and the input/result functions.
void register_all(Registry& registry);

// Registers internal kinds used only by the service's own tests ("_wait":
// waits a given time, polling cancellation, reporting progress).
void register_test_kinds(Registry& registry);

}  // namespace varimesh::jobs
