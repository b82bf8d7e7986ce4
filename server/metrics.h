#pragma once
// Request counters and latency histograms in Prometheus text format.
#include <array>
#include <map>
#include <mutex>
#include <string>
#include <tuple>

namespace varimesh::server {

class Metrics {
 public:
  void observe_request(const std::string& method, const std::string& route, int status, double seconds);
  // Renders request metrics plus the gauges given by the caller.
  std::string render(const std::map<std::string, double>& gauges,
                     const std::map<std::string, double>& jobs_by_state) const;

 private:
  static constexpr std::array<double, 10> buckets{0.001, 0.005, 0.01, 0.05, 0.1, 0.25, 0.5, 1, 5, 30};
  struct Latency {
    std::array<std::uint64_t, buckets.size()> counts{};
    std::uint64_t count = 0;
    double sum = 0;
  };
  mutable std::mutex mutex_;
  std::map<std::tuple<std::string, std::string, int>, std::uint64_t> requests_;
  std::map<std::string, Latency> latency_;  // by route
};

}  // namespace varimesh::server
