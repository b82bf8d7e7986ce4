#include "metrics.h"

#include <sstream>

namespace varimesh::server {

void Metrics::observe_request(const std::string& method, const std::string& route, int status, double seconds) {
  std::lock_guard lock(mutex_);
  ++requests_[{method, route, status}];
  Latency& l = latency_[route];
  for (size_t i = 0; i < buckets.size(); ++i)
    if (seconds <= buckets[i]) ++l.counts[i];
  ++l.count;
  l.sum += seconds;
}

std::string Metrics::render(const std::map<std::string, double>& gauges,
                            const std::map<std::string, double>& jobs_by_state) const {
  std::ostringstream out;
  for (const auto& [name, value] : gauges) out << "# TYPE " << name << " gauge\n" << name << " " << value << "\n";
  out << "# HELP varimesh_jobs Jobs by state\n# TYPE varimesh_jobs gauge\n";
  for (const auto& [state, value] : jobs_by_state) out << "varimesh_jobs{state=\"" << state << "\"} " << value << "\n";
  std::lock_guard lock(mutex_);
  out << "# HELP varimesh_http_requests_total HTTP requests by method, route and status\n"
         "# TYPE varimesh_http_requests_total counter\n";
  for (const auto& [key, count] : requests_) {
    const auto& [method, route, status] = key;
    out << "varimesh_http_requests_total{method=\"" << method << "\",route=\"" << route << "\",status=\"" << status
        << "\"} " << count << "\n";
  }
  out << "# HELP varimesh_http_request_duration_seconds Request latency by route\n"
         "# TYPE varimesh_http_request_duration_seconds histogram\n";
  for (const auto& [route, l] : latency_) {
    for (size_t i = 0; i < buckets.size(); ++i)
      out << "varimesh_http_request_duration_seconds_bucket{route=\"" << route << "\",le=\"" << buckets[i] << "\"} "
          << l.counts[i] << "\n";
    out << "varimesh_http_request_duration_seconds_bucket{route=\"" << route << "\",le=\"+Inf\"} " << l.count << "\n";
    out << "varimesh_http_request_duration_seconds_sum{route=\"" << route << "\"} " << l.sum << "\n";
    out << "varimesh_http_request_duration_seconds_count{route=\"" << route << "\"} " << l.count << "\n";
  }
  return out.str();
}

}  // namespace varimesh::server
