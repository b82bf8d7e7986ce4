#pragma once
// The progress sink every algorithm takes: a stage name, a fraction in [0,1],
// optional named figures, and a cancellation check.
#include <cstdint>
#include <map>
#include <string>
#include <string_view>

#include "common/error.h"

namespace varimesh {

using Figures = std::map<std::string, double>;

class Progress {
 public:
  virtual ~Progress() = default;

  // Announces where the work is. Implementations must be cheap: algorithms call
  // this from their inner loops (at most a few hundred times per second).
  virtual void report(std::string_view stage, double fraction, const Figures& figures = {}) = 0;

  // True once the caller wants the work to stop.
  virtual bool cancel_requested() const = 0;

  // Throws Cancelled when a stop was requested. Algorithms call this often
  // enough that a cancel takes effect within a second on any input.
  void check_cancelled() const {
    if (cancel_requested()) throw Cancelled();
  }
};

// A sink that ignores reports and never cancels: for tests and library use.
class NullProgress final : public Progress {
 public:
  void report(std::string_view, double, const Figures&) override {}
  bool cancel_requested() const override { return false; }
};

// Maps a sub-task's fractions [0,1] onto [low, high] of a parent sink, so a
// pipeline of stages reports one fraction that only grows.
class ProgressRange final : public Progress {
 public:
  ProgressRange(Progress& parent, double low, double high) : parent_(parent), low_(low), high_(high) {}
  void report(std::string_view stage, double fraction, const Figures& figures = {}) override {
    parent_.report(stage, low_ + (high_ - low_) * fraction, figures);
  }
  bool cancel_requested() const override { return parent_.cancel_requested(); }

 private:
  Progress& parent_;
  double low_, high_;
};

// Lets deep library code (the file readers) honour the cancellation of the job
// running on this thread without a Progress in every signature: a job opens a
// scope, and loops call CancellationScope::poll(i) as they go.
class CancellationScope {
 public:
  explicit CancellationScope(const Progress& progress) : previous_(current_) { current_ = &progress; }
  ~CancellationScope() { current_ = previous_; }
  CancellationScope(const CancellationScope&) = delete;
  CancellationScope& operator=(const CancellationScope&) = delete;

  // Checks every 65536th call (i is the loop counter): throws Cancelled on request.
  static void poll(std::uint64_t i) {
    if ((i & 0xFFFF) == 0 && current_) current_->check_cancelled();
  }

 private:
  static inline thread_local const Progress* current_ = nullptr;
  const Progress* previous_;
};

// Polls the sink only every `period` calls, so tight loops can call tick() freely.
class CancelPoller {
 public:
  explicit CancelPoller(const Progress& progress, unsigned period = 4096)
      : progress_(progress), period_(period) {}
  void tick() {
    if (++count_ >= period_) {
      count_ = 0;
      progress_.check_cancelled();
    }
  }

 private:
  const Progress& progress_;
  unsigned period_;
  unsigned count_ = 0;
};

}  // namespace varimesh
