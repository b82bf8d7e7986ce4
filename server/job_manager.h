#pragma once
// Queues jobs to a pool of worker threads, tracks live progress, persists every
// state change, and re-queues unfinished jobs after a restart.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "jobs/registry.h"
#include "store.h"

namespace varimesh::server {

struct JobManagerOptions {
  unsigned workers = 1;
  std::size_t max_queue = 1000;
  double time_limit_seconds = 3600;
  int max_attempts = 3;  // runs interrupted by crashes before a job is failed
};

class QueueFull : public std::runtime_error {
 public:
  QueueFull() : std::runtime_error("queue full") {}
};

class JobManager {
 public:
  JobManager(Store& store, const jobs::Registry& registry, JobManagerOptions options);
  ~JobManager();

  // Re-queues unfinished jobs from the store, then starts the workers.
  void start();
  // Stops taking jobs, lets running ones finish for up to `grace`, then
  // interrupts them; interrupted jobs stay queued in the store for the next start.
  void drain(std::chrono::milliseconds grace);

  // Persists and queues a new job. Throws QueueFull when the queue is at its limit.
  JobRecord submit(JobRecord job);
  // The job as the owner sees it now (live progress when running); nullopt if
  // it does not exist or belongs to someone else.
  std::optional<JobRecord> get(const std::string& id, const std::string& owner) const;
  std::optional<JobRecord> cancel(const std::string& id, const std::string& owner);

  // Blocks until the job changes after `version` or `timeout` passes. Returns
  // the current snapshot and updates `version`; nullopt when the job is unknown.
  std::optional<JobRecord> wait_for_change(const std::string& id, const std::string& owner,
                                           std::uint64_t& version, std::chrono::milliseconds timeout);

  std::size_t queue_depth() const;
  std::size_t running() const;
  bool draining() const { return draining_; }
  unsigned workers() const { return options_.workers; }

 private:
  struct LiveJob;
  class Sink;

  void worker_loop();
  void run_one(const std::shared_ptr<LiveJob>& live);
  void finish(const std::shared_ptr<LiveJob>& live);
  // Writes the job's newest state: serialised per job, so an older snapshot
  // can never land after a newer one.
  void persist(LiveJob& live);
  std::shared_ptr<LiveJob> live_job(const std::string& id) const;

  Store& store_;
  const jobs::Registry& registry_;
  JobManagerOptions options_;

  mutable std::mutex mutex_;
  std::condition_variable work_available_;
  std::condition_variable changed_;
  std::deque<std::string> queue_;
  std::map<std::string, std::shared_ptr<LiveJob>> live_;
  std::size_t running_ = 0;
  std::size_t reserved_ = 0;  // queue places taken by submissions being stored
  std::atomic<bool> draining_{false};
  std::atomic<bool> interrupt_{false};
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace varimesh::server
