#include "job_manager.h"

#include <cmath>

#include "log.h"
#include "problem.h"

namespace varimesh::server {
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {
constexpr std::size_t max_history_points = 10000;
}

struct JobManager::LiveJob {
  mutable std::mutex mutex;
  std::mutex write_mutex;  // orders the store writes of this job
  JobRecord record;
  std::uint64_t version = 1;
  std::atomic<bool> cancel{false};
  Clock::time_point deadline = Clock::time_point::max();
  Clock::time_point stage_started = Clock::now();
};

// The progress sink a running job reports to.
class JobManager::Sink final : public Progress {
 public:
  Sink(JobManager& manager, LiveJob& live) : manager_(manager), live_(live) {}

  void report(std::string_view stage, double fraction, const Figures& figures) override {
    {
      std::lock_guard lock(live_.mutex);
      JobRecord& r = live_.record;
      auto now = Clock::now();
      if (r.stage != stage) {
        close_stage(now);
        r.stage = std::string(stage);
      }
      if (std::isfinite(fraction)) r.fraction = std::clamp(fraction, 0.0, 1.0);
      for (const auto& [name, value] : figures) {
        if (!std::isfinite(value)) continue;
        r.figures[name] = value;
        json& series = r.history[name];
        if (!series.is_array()) series = json::array();
        if (series.size() < max_history_points) series.push_back(value);
      }
      ++live_.version;
    }
    manager_.changed_.notify_all();
  }

  bool cancel_requested() const override {
    return live_.cancel.load(std::memory_order_relaxed) || manager_.interrupt_.load(std::memory_order_relaxed) ||
           Clock::now() > live_.deadline;
  }

  // Adds the time spent in the current stage to the record (mutex held).
  void close_stage(Clock::time_point now) {
    JobRecord& r = live_.record;
    if (!r.stage.empty()) {
      double seconds = std::chrono::duration<double>(now - live_.stage_started).count();
      r.stage_seconds[r.stage] = r.stage_seconds.value(r.stage, 0.0) + seconds;
    }
    live_.stage_started = now;
  }

 private:
  JobManager& manager_;
  LiveJob& live_;
};

JobManager::JobManager(Store& store, const jobs::Registry& registry, JobManagerOptions options)
    : store_(store), registry_(registry), options_(options) {
  if (options_.workers == 0) options_.workers = 1;
}

JobManager::~JobManager() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  interrupt_ = true;
  work_available_.notify_all();
  for (auto& t : threads_)
    if (t.joinable()) t.join();
}

void JobManager::start() {
  std::size_t requeued = 0, given_up = 0;
  for (JobRecord record : store_.unfinished_jobs()) {
    if (record.state == "running" && record.attempts >= options_.max_attempts) {
      record.state = "failed";
      record.finished = now_seconds();
      record.error = make_problem(500, "interrupted_repeatedly",
                                  "the job was interrupted " + std::to_string(record.attempts) +
                                      " times (daemon crash or kill) and is not retried again");
      store_.update_job(record);
      ++given_up;
      continue;
    }
    if (record.cancel_requested) {
      record.state = "cancelled";
      record.finished = now_seconds();
      store_.update_job(record);
      continue;
    }
    record.state = "queued";
    record.stage.clear();
    record.fraction = 0;
    store_.update_job(record);
    auto live = std::make_shared<LiveJob>();
    live->record = record;
    std::lock_guard lock(mutex_);
    live_[record.id] = live;
    queue_.push_back(record.id);
    ++requeued;
  }
  if (requeued + given_up > 0) log_info("recovered unfinished jobs", {{"requeued", requeued}, {"failed", given_up}});
  for (unsigned i = 0; i < options_.workers; ++i) threads_.emplace_back([this] { worker_loop(); });
}

void JobManager::drain(std::chrono::milliseconds grace) {
  {
    std::lock_guard lock(mutex_);
    draining_ = true;  // workers take no new job from here on
  }
  work_available_.notify_all();
  changed_.notify_all();
  auto until = Clock::now() + grace;
  {
    std::unique_lock lock(mutex_);
    changed_.wait_until(lock, until, [&] { return running_ == 0; });
    stopping_ = true;
  }
  interrupt_ = true;
  work_available_.notify_all();
  for (auto& t : threads_)
    if (t.joinable()) t.join();
  threads_.clear();
}

JobRecord JobManager::submit(JobRecord job) {
  {
    std::lock_guard lock(mutex_);
    if (draining_ || queue_.size() + reserved_ >= options_.max_queue) throw QueueFull();
    ++reserved_;
  }
  job.state = "queued";
  job.created = now_seconds();
  try {
    store_.insert_job(job);
  } catch (...) {
    std::lock_guard lock(mutex_);
    --reserved_;
    throw;
  }
  auto live = std::make_shared<LiveJob>();
  live->record = job;
  {
    std::lock_guard lock(mutex_);
    --reserved_;
    live_[job.id] = live;
    queue_.push_back(job.id);
  }
  work_available_.notify_one();
  changed_.notify_all();
  return job;
}

std::shared_ptr<JobManager::LiveJob> JobManager::live_job(const std::string& id) const {
  std::lock_guard lock(mutex_);
  auto it = live_.find(id);
  return it == live_.end() ? nullptr : it->second;
}

std::optional<JobRecord> JobManager::get(const std::string& id, const std::string& owner) const {
  std::optional<JobRecord> record;
  if (auto live = live_job(id)) {
    std::lock_guard lock(live->mutex);
    record = live->record;
  } else {
    record = store_.find_job(id);
  }
  if (!record || record->owner != owner) return std::nullopt;
  return record;
}

std::optional<JobRecord> JobManager::cancel(const std::string& id, const std::string& owner) {
  auto live = live_job(id);
  if (!live) return get(id, owner);  // finished (or unknown): nothing to cancel
  JobRecord snapshot;
  {
    std::lock_guard lock(live->mutex);
    if (live->record.owner != owner) return std::nullopt;
    if (live->record.terminal()) return live->record;
    live->cancel = true;
    live->record.cancel_requested = true;
    if (live->record.state == "queued") {
      // Not started: finish it right here; the worker skips it when popped.
      live->record.state = "cancelled";
      live->record.finished = now_seconds();
    }
    ++live->version;
    snapshot = live->record;
  }
  persist(*live);
  if (snapshot.terminal()) {
    std::lock_guard lock(mutex_);
    live_.erase(id);
    queue_.erase(std::remove(queue_.begin(), queue_.end(), id), queue_.end());
  }
  changed_.notify_all();
  return snapshot;
}

std::optional<JobRecord> JobManager::wait_for_change(const std::string& id, const std::string& owner,
                                                     std::uint64_t& version, std::chrono::milliseconds timeout) {
  auto until = Clock::now() + timeout;
  for (;;) {
    auto live = live_job(id);
    if (!live) {
      // Finished and persisted: report it once as the final change.
      auto record = store_.find_job(id);
      if (!record || record->owner != owner) return std::nullopt;
      version = UINT64_MAX;
      return record;
    }
    {
      std::lock_guard lock(live->mutex);
      if (live->record.owner != owner) return std::nullopt;
      if (live->version != version || Clock::now() >= until || interrupt_) {
        version = live->version;
        return live->record;
      }
    }
    std::unique_lock lock(mutex_);
    changed_.wait_until(lock, std::min(until, Clock::now() + std::chrono::milliseconds(200)));
  }
}

std::size_t JobManager::queue_depth() const {
  std::lock_guard lock(mutex_);
  return queue_.size();
}

std::size_t JobManager::running() const {
  std::lock_guard lock(mutex_);
  return running_;
}

void JobManager::worker_loop() {
  for (;;) {
    std::shared_ptr<LiveJob> live;
    {
      std::unique_lock lock(mutex_);
      work_available_.wait(lock, [&] { return stopping_ || draining_ || !queue_.empty(); });
      if (stopping_ || draining_) return;
      std::string id = queue_.front();
      queue_.pop_front();
      auto it = live_.find(id);
      if (it == live_.end()) continue;  // cancelled while queued
      live = it->second;
      ++running_;
    }
    try {
      run_one(live);
    } catch (const std::exception& e) {
      // The store failed (disk full, I/O error): the job stays as it was in the
      // store and runs again after a restart. The worker lives on.
      log_error("cannot record a job's state", {{"request_id", live->record.request_id}, {"job", live->record.id},
                                                {"error", e.what()}});
    } catch (...) {
      log_error("unknown failure in a worker", {{"request_id", live->record.request_id}, {"job", live->record.id}});
    }
    {
      std::lock_guard lock(mutex_);
      --running_;
    }
    changed_.notify_all();
  }
}

void JobManager::run_one(const std::shared_ptr<LiveJob>& live) {
  JobRecord record;
  {
    std::lock_guard lock(live->mutex);
    if (live->record.state != "queued") return;
    live->record.state = "running";
    live->record.started = now_seconds();
    live->record.finished = 0;
    live->record.attempts += 1;
    live->record.error = nullptr;
    live->deadline = Clock::now() + std::chrono::milliseconds(std::int64_t(options_.time_limit_seconds * 1000));
    live->stage_started = Clock::now();
    ++live->version;
    record = live->record;
  }
  persist(*live);
  changed_.notify_all();
  log_info("job started", {{"request_id", record.request_id}, {"job", record.id}, {"kind", record.kind},
                          {"attempt", record.attempts}});

  Sink sink(*this, *live);
  const jobs::JobKind* kind = registry_.find(record.kind);
  std::string state = "succeeded";
  json error = nullptr;
  jobs::Outcome outcome;
  try {
    if (!kind) throw std::runtime_error("job kind '" + record.kind + "' is no longer registered");
    auto input = store_.find_input(record.input_id);
    auto bytes = input ? store_.blobs().get(input->sha256) : std::nullopt;
    if (!bytes) throw std::runtime_error("input " + record.input_id + " is missing from the store");
    CancellationScope readers_honour_cancel(sink);
    outcome = kind->run(jobs::Input{*bytes, input->format}, record.params, sink);
  } catch (const Cancelled&) {
    if (live->cancel) {
      state = "cancelled";
    } else if (interrupt_) {
      state = "queued";  // shutdown: run again on the next start
    } else {
      state = "failed";
      error = make_problem(504, "time_limit", "the job exceeded the time limit of " +
                                                  std::to_string(int(options_.time_limit_seconds)) + " s");
    }
  } catch (const InputError& e) {
    state = "failed";
    error = make_problem(e, 422);
  } catch (const std::bad_alloc&) {
    state = "failed";
    error = make_problem(500, "out_of_memory", "the job ran out of memory");
  } catch (const std::exception& e) {
    state = "failed";
    error = make_problem(500, "internal_error", e.what());
  } catch (...) {
    state = "failed";
    error = make_problem(500, "internal_error", "the job failed with an unknown error");
  }

  std::vector<ArtifactRecord> artifacts;
  if (state == "succeeded") {
    try {
      for (const auto& a : outcome.artifacts) {
        std::string sha = store_.blobs().put(a.bytes);
        artifacts.push_back({a.name, a.geometry, a.storage_format, sha, std::int64_t(a.bytes.size()), a.polygons});
      }
    } catch (const std::exception& e) {
      state = "failed";
      error = make_problem(500, "storage_error", std::string("cannot store the result: ") + e.what());
    }
  }

  {
    std::lock_guard lock(live->mutex);
    JobRecord& r = live->record;
    sink.close_stage(Clock::now());
    r.state = state;
    r.error = error;
    if (state == "queued") {
      // Interrupted by a shutdown, not by a crash: this run does not count.
      r.stage.clear();
      r.fraction = 0;
      r.attempts -= 1;
    } else {
      r.finished = now_seconds();
      if (state == "succeeded") {
        r.fraction = 1;
        r.statistics = std::move(outcome.statistics);
        r.artifacts = std::move(artifacts);
      }
    }
    ++live->version;
  }
  finish(live);
}

void JobManager::persist(LiveJob& live) {
  std::lock_guard order(live.write_mutex);
  JobRecord snapshot;
  {
    std::lock_guard lock(live.mutex);
    snapshot = live.record;
  }
  store_.update_job(snapshot);
}

void JobManager::finish(const std::shared_ptr<LiveJob>& live) {
  persist(*live);
  JobRecord record;
  {
    std::lock_guard lock(live->mutex);
    record = live->record;
  }
  if (record.terminal()) {
    std::lock_guard lock(mutex_);
    live_.erase(record.id);
  }
  changed_.notify_all();
  json fields = {{"request_id", record.request_id}, {"job", record.id}, {"state", record.state},
                 {"seconds", record.finished > 0 ? record.finished - record.started : 0.0}};
  if (!record.error.is_null()) fields["error"] = record.error.value("detail", "");
  log_info("job ended", fields);
}

}  // namespace varimesh::server
