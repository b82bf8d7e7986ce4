#pragma once
// Embedded persistence: job and input records in SQLite (WAL), inputs and
// results as content-addressed files written atomically (temp, fsync, rename).
#include <sqlite3.h>

#include <cstdint>
#include <filesystem>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace varimesh::server {

std::string sha256_hex(std::string_view bytes);

class BlobStore {
 public:
  explicit BlobStore(std::filesystem::path root);
  // Stores bytes under their sha256 and returns it. Atomic and durable: after
  // return the file survives a crash; a crash before leaves no partial file.
  std::string put(std::string_view bytes);
  std::string put(std::string_view bytes, const std::string& sha256);
  std::optional<std::string> get(const std::string& sha256) const;
  bool contains(const std::string& sha256) const;

 private:
  std::filesystem::path path_of(const std::string& sha256) const;
  std::filesystem::path root_;
};

struct InputRecord {
  std::string id, owner, sha256, format, geometry;
  std::int64_t size = 0, vertices = 0, faces = 0;
  double created = 0;
};

struct ArtifactRecord {
  std::string name, geometry, storage_format, sha256;
  std::int64_t size = 0;
  bool polygons = false;
};

struct JobRecord {
  std::string id;
  std::int64_t seq = 0;  // insertion order, the paging cursor
  std::string owner, kind, input_id;
  nlohmann::json params = nlohmann::json::object();
  std::string state = "queued";  // queued, running, succeeded, failed, cancelled
  std::string stage;
  double fraction = 0;
  nlohmann::json figures = nlohmann::json::object();
  nlohmann::json history = nlohmann::json::object();  // figure name -> series
  nlohmann::json stage_seconds = nlohmann::json::object();
  nlohmann::json statistics = nlohmann::json::object();
  nlohmann::json error;  // null or problem object
  std::vector<ArtifactRecord> artifacts;
  double created = 0, started = 0, finished = 0;
  int attempts = 0;
  bool cancel_requested = false;
  std::string request_id;  // of the submission, carried on the job's log lines

  bool terminal() const { return state == "succeeded" || state == "failed" || state == "cancelled"; }
};

struct JobQuery {
  std::string owner;
  std::int64_t limit = 50;
  std::optional<std::int64_t> before_seq;
  std::string state, kind;
};

class Store {
 public:
  explicit Store(const std::filesystem::path& data_dir);
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  BlobStore& blobs() { return blobs_; }

  void insert_input(const InputRecord& input);
  std::optional<InputRecord> find_input(const std::string& id) const;

  // Inserts a new job and sets its seq.
  void insert_job(JobRecord& job);
  void update_job(const JobRecord& job);
  std::optional<JobRecord> find_job(const std::string& id) const;
  std::vector<JobRecord> list_jobs(const JobQuery& query) const;
  // Jobs that were queued or running, oldest first: to re-queue after a restart.
  std::vector<JobRecord> unfinished_jobs() const;
  std::map<std::string, std::int64_t> count_jobs_by_state() const;

 private:
  void exec(const char* sql) const;
  int lock_fd_ = -1;  // flock on <data_dir>/lock; initialised before the blob store cleans tmp/
  BlobStore blobs_;
  sqlite3* db_ = nullptr;
  mutable std::mutex mutex_;
};

}  // namespace varimesh::server
