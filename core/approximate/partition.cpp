#include "approximate/partition.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <queue>

namespace varimesh::approximate {
namespace {

// 12 bytes: the queue holds up to three entries per face.
struct QueueEntry {
  float error;
  Index face;
  Index proxy;
  bool operator>(const QueueEntry& o) const { return error > o.error; }
};

// The working state of the optimisation.
struct State {
  const FaceGeometry& faces;
  const TriangleAdjacency& adjacency;
  Metric metric;
  std::vector<Index> label;
  std::vector<Proxy> proxies;
  std::vector<ProxyMoments> moments;
  std::vector<double> region_error;
  std::vector<double> face_error_cache;  // error of each face against its own region's proxy
  double energy = 0;

  std::size_t face_count() const { return label.size(); }
};

// Fits every region's proxy to its faces, then evaluates the energy.
void fit_and_measure(State& s) {
  const std::size_t k = s.proxies.size();
  s.moments.assign(k, ProxyMoments{});
  for (std::size_t f = 0; f < s.face_count(); ++f) s.moments[s.label[f]].add(s.faces, Index(f));
  tbb::parallel_for(std::size_t(0), k, [&](std::size_t r) {
    if (s.moments[r].area > 0) s.proxies[r] = fit_proxy(s.moments[r], s.metric);
  });
  s.face_error_cache.resize(s.face_count());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, s.face_count(), 4096), [&](const auto& range) {
    for (std::size_t f = range.begin(); f != range.end(); ++f)
      s.face_error_cache[f] = face_error(s.faces, Index(f), s.proxies[s.label[f]], s.metric);
  });
  s.region_error.assign(k, 0.0);
  for (std::size_t f = 0; f < s.face_count(); ++f) s.region_error[s.label[f]] += s.face_error_cache[f];
  s.energy = std::accumulate(s.region_error.begin(), s.region_error.end(), 0.0);
}

// For each region, the face that fits its proxy best: the next flooding's seeds.
std::vector<Index> best_seeds(const State& s) {
  std::vector<Index> seed(s.proxies.size(), -1);
  std::vector<double> best(s.proxies.size(), INFINITY);
  for (std::size_t f = 0; f < s.face_count(); ++f) {
    Index r = s.label[f];
    if (s.face_error_cache[f] < best[r]) {
      best[r] = s.face_error_cache[f];
      seed[r] = Index(f);
    }
  }
  return seed;
}

// Adds up to `count` proxies at the worst faces of the worst regions
// (farthest-point insertion). A batch is shared among regions in proportion to
// their error, so flat regions get none and seeding takes log k floodings.
// Returns the seeds of all regions for the next flooding.
std::vector<Index> insert_proxies(State& s, std::size_t count) {
  std::vector<Index> seeds = best_seeds(s);
  const std::size_t k = s.proxies.size();
  double total = std::accumulate(s.region_error.begin(), s.region_error.end(), 0.0);
  if (!(total > 0) || count == 0) return seeds;

  // Largest-remainder apportionment of `count` insertions.
  std::vector<std::size_t> quota(k, 0);
  std::vector<std::pair<double, Index>> remainder;
  std::size_t given = 0;
  for (std::size_t r = 0; r < k; ++r) {
    double exact = double(count) * s.region_error[r] / total;
    quota[r] = std::size_t(exact);
    given += quota[r];
    remainder.push_back({exact - double(quota[r]), Index(r)});
  }
  std::sort(remainder.begin(), remainder.end(), [](const auto& a, const auto& b) { return a.first > b.first || (a.first == b.first && a.second < b.second); });
  for (std::size_t i = 0; given < count && i < remainder.size(); ++i)
    if (s.region_error[remainder[i].second] > 0) {
      ++quota[remainder[i].second];
      ++given;
    }

  // The worst faces of each region, excluding its seed.
  std::vector<std::vector<std::pair<double, Index>>> candidates(k);
  for (std::size_t f = 0; f < s.face_count(); ++f) {
    Index r = s.label[f];
    if (quota[r] == 0 || Index(f) == seeds[r] || !(s.face_error_cache[f] > 0)) continue;
    auto& c = candidates[r];
    c.push_back({s.face_error_cache[f], Index(f)});
    if (c.size() > 4 * quota[r]) {  // keep the list short: only the worst matter
      std::nth_element(c.begin(), c.begin() + std::ptrdiff_t(quota[r]), c.end(), std::greater<>());
      c.resize(quota[r]);
    }
  }
  for (std::size_t r = 0; r < k; ++r) {
    auto& c = candidates[r];
    std::sort(c.begin(), c.end(), std::greater<>());
    for (std::size_t i = 0; i < std::min(quota[r], c.size()); ++i) {
      Index f = c[i].second;
      s.proxies.push_back({s.faces.centroid[f], s.faces.normal[f]});
      seeds.push_back(f);
    }
  }
  return seeds;
}

void reflood(State& s, const std::vector<Index>& seeds, CancelPoller& poller) {
  s.label = flood(s.faces, s.adjacency, seeds, s.proxies, s.metric, poller);
  fit_and_measure(s);
}

struct Merge {
  Index keep = -1, remove = -1;
  double added_error = INFINITY;
};

// The adjacent pair whose merge adds the least distortion (closed form, from moments).
Merge cheapest_merge(const State& s) {
  std::vector<std::uint64_t> pairs;
  for (std::size_t f = 0; f < s.face_count(); ++f)
    for (Index g : s.adjacency.neighbor[f])
      if (g > Index(f) && s.label[g] != s.label[f]) {
        auto a = std::uint64_t(std::min(s.label[f], s.label[g])), b = std::uint64_t(std::max(s.label[f], s.label[g]));
        pairs.push_back((a << 32) | b);
      }
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  Merge best;
  for (auto key : pairs) {
    Index a = Index(key >> 32), b = Index(key & 0xffffffffu);
    ProxyMoments merged = s.moments[a];
    merged.add(s.moments[b]);
    double added = fitted_error(merged, s.metric) - fitted_error(s.moments[a], s.metric) -
                   fitted_error(s.moments[b], s.metric);
    if (added < best.added_error) best = {a, b, added};
  }
  return best;
}

// Deletes region `m.remove` by merging it into `m.keep`; the last region takes
// the freed index so labels stay dense.
void apply_merge(State& s, const Merge& m) {
  Index last = Index(s.proxies.size()) - 1;
  for (auto& l : s.label) {
    if (l == m.remove) l = m.keep;
  }
  if (m.remove != last) {
    for (auto& l : s.label)
      if (l == last) l = m.remove;
    s.proxies[m.remove] = s.proxies[last];
  }
  s.proxies.pop_back();
  fit_and_measure(s);
}

// Teleportation (2.3.2.7): delete the cheapest region and reinsert it where the
// error is worst, when the deletion costs less than half the worst region's error.
bool teleport(State& s, CancelPoller& poller) {
  if (s.proxies.size() < 2) return false;
  Merge m = cheapest_merge(s);
  if (m.keep < 0) return false;
  double worst = *std::max_element(s.region_error.begin(), s.region_error.end());
  if (!(m.added_error < 0.5 * worst)) return false;
  apply_merge(s, m);
  reflood(s, insert_proxies(s, 1), poller);
  return true;
}

double normalize(double energy, double area, double diagonal, Metric metric) {
  if (!(area > 0)) return 0;
  return metric == Metric::L21 ? energy / area : energy / (area * diagonal * diagonal);
}

Partition to_partition(const State& s) {
  Partition p;
  p.face_label = s.label;
  p.proxies = s.proxies;
  p.region_error = s.region_error;
  p.energy = s.energy;
  return p;
}

}  // namespace

std::vector<Index> flood(const FaceGeometry& faces, const TriangleAdjacency& adjacency, const std::vector<Index>& seeds,
                         const std::vector<Proxy>& proxies, Metric metric, CancelPoller& poller) {
  std::vector<Index> label(adjacency.neighbor.size(), -1);
  std::vector<QueueEntry> storage;
  storage.reserve(adjacency.neighbor.size() * 2);
  std::priority_queue<QueueEntry, std::vector<QueueEntry>, std::greater<>> queue(std::greater<>{}, std::move(storage));
  // An entry that cannot beat one already queued for the same face would only
  // be popped and dropped: skip it (the queue then holds about one entry a face).
  std::vector<float> best_queued(adjacency.neighbor.size(), INFINITY);
  auto push_neighbours = [&](Index f, Index proxy) {
    for (Index g : adjacency.neighbor[f]) {
      if (g < 0 || label[g] >= 0) continue;
      float error = float(face_error(faces, g, proxies[proxy], metric));
      if (error >= best_queued[g]) continue;
      best_queued[g] = error;
      queue.push({error, g, proxy});
    }
  };
  for (std::size_t r = 0; r < seeds.size(); ++r)
    if (seeds[r] >= 0 && label[seeds[r]] < 0) label[seeds[r]] = Index(r);
  for (std::size_t r = 0; r < seeds.size(); ++r)
    if (seeds[r] >= 0 && label[seeds[r]] == Index(r)) push_neighbours(seeds[r], Index(r));
  while (!queue.empty()) {
    poller.tick();
    QueueEntry e = queue.top();
    queue.pop();
    if (label[e.face] >= 0) continue;
    label[e.face] = e.proxy;
    push_neighbours(e.face, e.proxy);
  }
  return label;
}

Partition partition_mesh(const FaceGeometry& faces, const TriangleAdjacency& adjacency,
                         const std::vector<Index>& component, std::size_t component_count, double bbox_diagonal,
                         const PartitionOptions& options, Progress& progress) {
  CancelPoller poller(progress);
  const std::size_t face_count = faces.area.size();
  const double total_area = std::accumulate(faces.area.begin(), faces.area.end(), 0.0);
  State s{faces, adjacency, options.metric, {}, {}, {}, {}, {}, 0};
  auto normalized = [&] { return normalize(s.energy, total_area, bbox_diagonal, options.metric); };

  // One proxy per connected component, seeded at its first face.
  std::vector<Index> seeds(component_count, -1);
  for (std::size_t f = 0; f < face_count; ++f)
    if (seeds[component[f]] < 0) seeds[component[f]] = Index(f);
  for (Index f : seeds) s.proxies.push_back({faces.centroid[f], faces.normal[f]});
  reflood(s, seeds, poller);

  // Seeding: insert proxies at the worst faces, doubling the count each round,
  // with a few Lloyd relaxations after each round.
  auto target_reached = [&] {
    if (options.proxies) return s.proxies.size() >= *options.proxies;
    return normalized() <= options.tolerance.value_or(0) || s.proxies.size() >= face_count;
  };
  while (!target_reached()) {
    std::size_t batch = s.proxies.size();
    if (options.proxies) batch = std::min(batch, *options.proxies - s.proxies.size());
    else batch = std::max<std::size_t>(1, batch / 2);  // finer steps: stop close to the tolerance
    std::size_t before = s.proxies.size();
    reflood(s, insert_proxies(s, batch), poller);
    if (s.proxies.size() == before) break;  // nothing left to split
    for (int relaxation = 0; relaxation < options.seeding_relaxations; ++relaxation) {
      double previous = s.energy;
      reflood(s, best_seeds(s), poller);
      if (!(s.energy < previous * (1 - 1e-3))) break;
    }
    progress.report("seeding", 0.3 * std::min(1.0, double(s.proxies.size()) / double(options.proxies.value_or(2 * s.proxies.size()))),
                    {{"proxies", double(s.proxies.size())}, {"energy", s.energy}});
  }

  // Lloyd iterations. Flooding does not guarantee descent: a step that raises
  // the energy is undone and counts as settled. A settled partition gets a
  // teleportation attempt (as do regular intervals); when none is worth it, stop.
  Partition best = to_partition(s);
  std::vector<double> history{s.energy};
  int teleports = 0, iteration = 0;
  for (iteration = 1; iteration <= options.max_iterations; ++iteration) {
    const double previous = s.energy;
    std::vector<Index> saved_label = s.label;
    std::vector<Proxy> saved_proxies = s.proxies;
    reflood(s, best_seeds(s), poller);
    bool settled = false;
    if (s.energy > previous) {
      s.label = std::move(saved_label);
      s.proxies = std::move(saved_proxies);
      fit_and_measure(s);
      settled = true;
    } else {
      history.push_back(s.energy);
      settled = previous == 0 || (previous - s.energy) / previous < options.convergence;
    }
    bool due = options.teleportation && (settled || (options.teleport_interval > 0 && iteration % options.teleport_interval == 0));
    if (due && teleport(s, poller)) {
      ++teleports;
      history.push_back(s.energy);
      settled = false;
    }
    if (s.energy <= best.energy) best = to_partition(s);
    progress.report("lloyd", 0.3 + 0.7 * double(iteration) / double(std::max(1, options.max_iterations)),
                    {{"iteration", double(iteration)}, {"energy", s.energy}, {"proxies", double(s.proxies.size())}});
    if (settled) break;
  }
  best.energy_per_iteration = std::move(history);
  best.iterations = std::min(iteration, options.max_iterations);
  best.teleports = teleports;
  best.normalized_energy = normalize(best.energy, total_area, bbox_diagonal, options.metric);
  return best;
}

}  // namespace varimesh::approximate
