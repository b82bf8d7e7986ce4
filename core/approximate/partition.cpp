#include "approximate/partition.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <cmath>
#include <limits>
#include <numeric>

namespace varimesh::approximate {
namespace {

// The flooding queue: entries bucketed by the top 17 bits of their error's
// float bit pattern (non-negative floats order like their bits), i.e. errors
// within 1/256 of each other share a bucket and leave it in LIFO order. Push and
// pop are O(1) (a three-level bitmap finds the lowest non-empty bucket), which
// makes flooding, the hot loop of VSA, several times cheaper than a binary heap.
class BucketQueue {
 public:
  // The bucket heads come from calloc: a fresh mapping of zero pages, so only
  // the pages of buckets in use are ever touched (a new worker process would
  // otherwise fault in all 256 KiB before its first flooding).
  BucketQueue() : head_(static_cast<Index*>(std::calloc(kBuckets, sizeof(Index)))) {
    if (!head_) throw std::bad_alloc();
  }
  ~BucketQueue() { std::free(head_); }
  BucketQueue(const BucketQueue&) = delete;
  BucketQueue& operator=(const BucketQueue&) = delete;

  // Popping the last entry leaves every bucket empty again; only the entry
  // storage needs clearing, so one queue serves many floodings.
  bool empty() const { return top_ == 0; }
  void clear() {
    while (!empty()) pop();
    entries_.clear();
  }
  // Frees the entry storage when it grew past `max_entries`, so a worker
  // thread does not keep the memory of its largest job.
  void trim(std::size_t max_entries) {
    if (entries_.capacity() > max_entries) std::vector<Entry>().swap(entries_);
  }

  void push(float error, Index face, Index proxy) {
    std::uint32_t b = bucket_of(error);
    entries_.push_back({face, proxy, head_[b]});
    if (head_[b] == kNone) mark(b);
    head_[b] = Index(entries_.size());
  }

  // Removes an entry of the lowest non-empty bucket; returns {face, proxy}.
  std::pair<Index, Index> pop() {
    std::uint32_t w1 = std::uint32_t(std::countr_zero(top_));
    std::uint32_t w0 = w1 * 64 + std::uint32_t(std::countr_zero(middle_[w1]));
    std::uint32_t b = w0 * 64 + std::uint32_t(std::countr_zero(low_[w0]));
    const Entry& e = entries_[std::size_t(head_[b] - 1)];
    head_[b] = e.next;
    if (head_[b] == kNone) unmark(b);
    return {e.face, e.proxy};
  }

 private:
  static constexpr std::uint32_t kBits = 16;  // sign bit excluded: 2^16 buckets
  static constexpr std::uint32_t kBuckets = 1u << kBits;
  static constexpr Index kNone = 0;  // bucket heads and links hold entry index + 1
  struct Entry {
    Index face, proxy, next;
  };
  static std::uint32_t bucket_of(float error) {
    // Masking the sign maps -0 to 0 and keeps a (never expected) NaN in range.
    return (std::bit_cast<std::uint32_t>(std::max(error, 0.0f)) & 0x7fffffffu) >> (31 - kBits);
  }
  void mark(std::uint32_t b) {
    low_[b / 64] |= std::uint64_t(1) << (b % 64);
    middle_[b / 4096] |= std::uint64_t(1) << (b / 64 % 64);
    top_ |= std::uint64_t(1) << (b / 4096);
  }
  void unmark(std::uint32_t b) {
    low_[b / 64] &= ~(std::uint64_t(1) << (b % 64));
    if (low_[b / 64] == 0) {
      middle_[b / 4096] &= ~(std::uint64_t(1) << (b / 64 % 64));
      if (middle_[b / 4096] == 0) top_ &= ~(std::uint64_t(1) << (b / 4096));
    }
  }
  std::vector<Entry> entries_;
  Index* head_;
  std::array<std::uint64_t, kBuckets / 64> low_{};
  std::array<std::uint64_t, kBuckets / 4096> middle_{};
  std::uint64_t top_ = 0;
};

// Flooding (2.3.2.6) of the faces labelled -1 in `label`, from the seed
// faces (seed i grows region i; a seed already labelled is skipped) and from
// the labelled `sources`, which grow their own regions into the free faces.
void flood_free_faces(const FaceGeometry& faces, const TriangleAdjacency& adjacency, const std::vector<Index>& seeds,
                      const std::vector<Index>& sources, const std::vector<Proxy>& proxies, Metric metric,
                      CancelPoller& poller, std::vector<Index>& label) {
  thread_local BucketQueue queue;  // reused: clearing 2^16 buckets would cost more than a small flooding
  queue.clear();
  // An entry that cannot beat one already queued for the same face would only
  // be popped and dropped: skip it (the queue then holds about one entry a face).
  thread_local std::vector<float> best_queued;  // reused: small models flood many times a job
  best_queued.assign(adjacency.neighbor.size(), INFINITY);
  // L2,1 errors scale with the area, L2 errors with area × distance².
  const double scale = metric == Metric::L2 ? faces.priority_scale * faces.priority_scale : faces.priority_scale;
  auto push_neighbours = [&](Index f, Index proxy) {
    for (Index g : adjacency.neighbor[f]) {
      if (g < 0 || label[g] >= 0) continue;
      // Clamped below float infinity, the "nothing queued" mark: an error
      // past it would leave the face unlabelled.
      float error = float(std::min(face_error(faces, g, proxies[proxy], metric) * scale, double(std::numeric_limits<float>::max())));
      if (error >= best_queued[g]) continue;
      best_queued[g] = error;
      queue.push(error, g, proxy);
    }
  };
  std::vector<char> seeded(seeds.size(), 0);
  for (std::size_t r = 0; r < seeds.size(); ++r)
    if (seeds[r] >= 0 && label[seeds[r]] < 0) {
      label[seeds[r]] = Index(r);
      seeded[r] = 1;
    }
  for (std::size_t r = 0; r < seeds.size(); ++r)
    if (seeded[r]) push_neighbours(seeds[r], Index(r));
  for (Index f : sources) push_neighbours(f, label[f]);
  while (!queue.empty()) {
    poller.tick();
    auto [face, proxy] = queue.pop();
    if (label[face] >= 0) continue;
    label[face] = proxy;
    push_neighbours(face, proxy);
  }
  queue.trim(std::size_t(1) << 22);
  if (best_queued.capacity() > (std::size_t(1) << 22)) std::vector<float>().swap(best_queued);  // not kept past a large job
}

// The working state of the optimisation.
struct State {
  const FaceGeometry& faces;
  const TriangleAdjacency& adjacency;
  Metric metric;
  int boundary_passes;
  std::vector<Index> label{};
  std::vector<Proxy> proxies{};
  std::vector<ProxyMoments> moments{};
  std::vector<double> region_error{};
  std::vector<double> face_error_cache{};  // error of each face against its own region's proxy
  double energy = 0;
  // refine_boundaries: the pass that last listed each face for the next pass,
  // and whether it waits in the current pass's list.
  std::vector<std::uint32_t> listed{};
  std::vector<char> pending{};
  std::vector<Index> next_candidates{};  // storage the passes hand back and forth
  std::uint32_t pass_stamp = 0;
  // Per face its connected component, and per component whether merges must
  // leave it two regions (see keep_two_regions below); empty: no such rule.
  const std::vector<Index>* component = nullptr;
  std::vector<char> keep_two{};

  std::size_t face_count() const { return label.size(); }
};

// Runs body(chunk, begin, end) over a fixed split of the faces, in parallel.
// The split does not depend on the thread count, so per-chunk sums combined in
// chunk order give the same bits on every machine.
template <typename Body>
void for_each_face_chunk(std::size_t face_count, std::size_t chunks, Body&& body) {
  auto run = [&](std::size_t c) { body(c, face_count * c / chunks, face_count * (c + 1) / chunks); };
  if (chunks == 1) run(0);  // small meshes: not worth waking the thread pool
  else tbb::parallel_for(std::size_t(0), chunks, run);
}

constexpr std::size_t kFacesPerChunk = 32768;

// Each chunk keeps a sum per region: at most as many chunks as faces per region.
std::size_t chunk_count(const State& s) {
  const std::size_t per_region = s.face_count() / std::max<std::size_t>(1, s.proxies.size());
  return std::clamp<std::size_t>(std::min(s.face_count() / kFacesPerChunk, per_region), 1, 8);
}

// The moments of every region, summed from its faces. Chunk 0 sums straight
// into the state and the others (if any) into their own copies, added on in
// chunk order: a mesh of one chunk needs no copies.
void accumulate_moments(State& s) {
  const std::size_t k = s.proxies.size(), n = s.face_count(), chunks = chunk_count(s);
  const bool second_order = s.metric == Metric::L2;
  s.moments.assign(k, ProxyMoments{});
  std::vector<std::vector<ProxyMoments>> other(chunks - 1);
  for (auto& sums : other) sums.resize(k);
  for_each_face_chunk(n, chunks, [&](std::size_t c, std::size_t begin, std::size_t end) {
    auto& sums = c == 0 ? s.moments : other[c - 1];
    for (std::size_t f = begin; f < end; ++f) sums[s.label[f]].add(s.faces, Index(f), second_order);
  });
  for (const auto& sums : other)
    for (std::size_t r = 0; r < k; ++r) s.moments[r].add(sums[r]);
}

void fit_proxies(State& s) {
  auto fit = [&](std::size_t r) {
    if (s.moments[r].area > 0) s.proxies[r] = fit_proxy(s.moments[r], s.metric);
  };
  if (chunk_count(s) == 1 || s.metric == Metric::L21) {  // an L2,1 fit is a normalisation: cheap
    for (std::size_t r = 0; r < s.proxies.size(); ++r) fit(r);
  } else {
    tbb::parallel_for(std::size_t(0), s.proxies.size(), fit);
  }
}

// Error of every face against its region's proxy, per region and in total
// (chunks summed as in accumulate_moments).
void measure(State& s) {
  const std::size_t k = s.proxies.size(), n = s.face_count(), chunks = chunk_count(s);
  s.face_error_cache.resize(n);
  s.region_error.assign(k, 0.0);
  std::vector<std::vector<double>> other(chunks - 1);
  for (auto& sums : other) sums.assign(k, 0.0);
  for_each_face_chunk(n, chunks, [&](std::size_t c, std::size_t begin, std::size_t end) {
    auto& sums = c == 0 ? s.region_error : other[c - 1];
    for (std::size_t f = begin; f < end; ++f) {
      double e = face_error(s.faces, Index(f), s.proxies[s.label[f]], s.metric);
      s.face_error_cache[f] = e;
      sums[s.label[f]] += e;
    }
  });
  for (const auto& sums : other)
    for (std::size_t r = 0; r < k; ++r) s.region_error[r] += sums[r];
  s.energy = std::accumulate(s.region_error.begin(), s.region_error.end(), 0.0);
}

// Fits every region's proxy to its faces, then evaluates the energy.
void fit_and_measure(State& s) {
  accumulate_moments(s);
  fit_proxies(s);
  measure(s);
}

// For each region, the face that fits its proxy best: the next flooding's seeds.
std::vector<Index> best_seeds(const State& s) {
  const std::size_t k = s.proxies.size(), chunks = chunk_count(s);
  // Per chunk, then merged in chunk order: ties go to the lowest face, as in one pass.
  using Best = std::vector<std::pair<double, Index>>;
  Best best(k, {INFINITY, -1});
  std::vector<Best> other(chunks - 1);
  for (Best& chunk_best : other) chunk_best.assign(k, {INFINITY, -1});
  for_each_face_chunk(s.face_count(), chunks, [&](std::size_t c, std::size_t begin, std::size_t end) {
    Best& chunk_best = c == 0 ? best : other[c - 1];
    for (std::size_t f = begin; f < end; ++f) {
      auto& b = chunk_best[s.label[f]];
      if (s.face_error_cache[f] < b.first) b = {s.face_error_cache[f], Index(f)};
    }
  });
  for (const Best& chunk_best : other)
    for (std::size_t r = 0; r < k; ++r)
      if (chunk_best[r].first < best[r].first) best[r] = chunk_best[r];
  std::vector<Index> seed(k);
  for (std::size_t r = 0; r < k; ++r) seed[r] = best[r].second;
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

  // The worst faces of each region, excluding its seed: per chunk of faces in
  // parallel, each list cut to the region's quota (the worst of the union are
  // among the worst of each chunk), then merged.
  using Candidates = std::vector<std::vector<std::pair<double, Index>>>;
  const std::size_t chunks = chunk_count(s);
  std::vector<Candidates> per_chunk(chunks, Candidates(k));
  auto keep_worst = [&](std::vector<std::pair<double, Index>>& c, std::size_t quota) {
    std::nth_element(c.begin(), c.begin() + std::ptrdiff_t(quota), c.end(), std::greater<>());
    c.resize(quota);
  };
  for_each_face_chunk(s.face_count(), chunks, [&](std::size_t chunk, std::size_t begin, std::size_t end) {
    for (std::size_t f = begin; f < end; ++f) {
      Index r = s.label[f];
      if (quota[r] == 0 || Index(f) == seeds[r] || !(s.face_error_cache[f] > 0)) continue;
      auto& c = per_chunk[chunk][r];
      c.push_back({s.face_error_cache[f], Index(f)});
      if (c.size() > 4 * quota[r]) keep_worst(c, quota[r]);  // keep the list short: only the worst matter
    }
  });
  Candidates candidates = std::move(per_chunk[0]);
  for (std::size_t chunk = 1; chunk < chunks; ++chunk)
    for (std::size_t r = 0; r < k; ++r)
      candidates[r].insert(candidates[r].end(), per_chunk[chunk][r].begin(), per_chunk[chunk][r].end());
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

// True when every face around vertex v other than `f` lies in `region` and the
// fan is closed: then f's two neighbours in the region stay connected without f.
bool fan_keeps_region_connected(const State& s, Index v, Index f, Index region) {
  for (Index i = s.adjacency.vertex_start[v]; i < s.adjacency.vertex_start[v + 1]; ++i) {
    Index g = s.adjacency.vertex_faces[i];
    if (g == f) continue;
    if (s.label[g] != region) return false;
    for (Index h : s.adjacency.neighbor[g])
      if (h < 0) return false;
  }
  return true;
}

// Flooding is greedy: a face on a region boundary can end up in the region
// that reached it first rather than the one whose proxy fits it best. With the
// proxies fixed, move such faces across when the donor region stays connected;
// every move lowers the energy.
// `candidates`: the faces to try; empty means all faces. The neighbours of a
// face that moves are tried again later in the pass. On return `candidates`
// holds the faces found on a region boundary, each once: the next pass's.
// `update_moments`: keep s.moments in step with the moves. Returns the number
// of faces moved: after a pass with fitted proxies that moves none, refitting
// changes nothing and every further pass would move none either.
std::size_t refine_boundaries(State& s, std::vector<Index>& candidates, bool update_moments) {
  if (s.listed.size() != s.face_count()) {
    s.listed.assign(s.face_count(), 0);
    s.pending.assign(s.face_count(), 0);
  }
  const std::uint32_t stamp = ++s.pass_stamp;
  std::vector<Index>& next = s.next_candidates;
  next.clear();
  if (candidates.empty()) {
    candidates.resize(s.face_count());
    std::iota(candidates.begin(), candidates.end(), Index(0));
  }
  for (Index f : candidates) s.pending[f] = 1;
  std::size_t moves = 0;
  for (std::size_t c = 0; c < candidates.size(); ++c) {
    const Index f = candidates[c];
    s.pending[f] = 0;
    const Index own = s.label[f];
    const auto& around = s.adjacency.neighbor[f];
    auto inside = [&](Index g) { return g < 0 || s.label[g] == own; };
    if (inside(around[0]) && inside(around[1]) && inside(around[2])) continue;  // not on a region boundary
    if (s.listed[f] != stamp) {
      s.listed[f] = stamp;
      next.push_back(f);
    }
    int same = 0;
    Index best = -1;
    double best_error = face_error(s.faces, f, s.proxies[own], s.metric);
    const double own_error = best_error;
    for (Index g : around) {
      if (g < 0) continue;
      if (s.label[g] == own) {
        ++same;
        continue;
      }
      double e = face_error(s.faces, f, s.proxies[s.label[g]], s.metric);
      if (e < best_error) {
        best_error = e;
        best = s.label[g];
      }
    }
    if (best < 0 || same == 0 || !(best_error < own_error * (1 - 1e-6))) continue;
    if (same == 2) {
      // The two same-region neighbours share the corner opposite the other edge.
      int lonely = 0;
      for (int i = 0; i < 3; ++i)
        if (around[i] < 0 || s.label[around[i]] != own) lonely = i;
      Index corner = s.faces.vertices[f][(lonely + 2) % 3];
      if (!fan_keeps_region_connected(s, corner, f, own)) continue;
    }
    s.label[f] = best;
    ++moves;
    // A move can put the neighbours on a boundary: try them later in this pass.
    for (Index g : around)
      if (g >= 0 && !s.pending[g]) {
        s.pending[g] = 1;
        candidates.push_back(g);
      }
    if (update_moments) {
      s.moments[own].remove(s.faces, f, s.metric == Metric::L2);
      s.moments[best].add(s.faces, f, s.metric == Metric::L2);
    }
  }
  candidates.swap(next);
  return moves;
}

// After a flooding: boundary refinement, proxy fitting and the energy.
// `boundary_faces`: the faces the first boundary pass tries (empty: all).
void settle(State& s, std::vector<Index> boundary_faces) {
  // The first pass uses the proxies the flooding grew from; later passes the
  // proxies refitted to the moved faces.
  if (s.boundary_passes > 0) refine_boundaries(s, boundary_faces, false);
  accumulate_moments(s);
  fit_proxies(s);
  for (int pass = 1; pass < s.boundary_passes; ++pass) {
    if (refine_boundaries(s, boundary_faces, true) == 0) break;  // the proxies stay: so would the faces
    fit_proxies(s);
  }
  measure(s);
}

void reflood(State& s, const std::vector<Index>& seeds, CancelPoller& poller) {
  s.label = flood(s.faces, s.adjacency, seeds, s.proxies, s.metric, poller);
  settle(s, {});
}

// The faces of `label` cut off from their region's seed: for every region
// with faces in the zone (before or after its new flooding), those not
// connected to its seed face within the region. Empty when every such region
// is one piece; nullopt when one has no seed (best_seeds found no finite
// error in it), which also leaves faces unlabelled.
std::optional<std::vector<Index>> faces_cut_off(const State& s, const std::vector<Index>& label,
                                                const std::vector<Index>& zone, const std::vector<Index>& seeds) {
  const std::size_t k = s.proxies.size(), n = s.face_count();
  for (Index f : zone)
    if (label[f] < 0) return std::nullopt;
  std::vector<char> touched(k, 0);
  for (Index f : zone) touched[label[f]] = touched[s.label[f]] = 1;
  std::vector<Index> size(k, 0);
  for (std::size_t f = 0; f < n; ++f)
    if (touched[label[f]]) ++size[label[f]];
  std::vector<char> reached(n, 0);
  std::vector<Index> stack;
  bool split = false;
  for (std::size_t r = 0; r < k; ++r) {
    if (!touched[r]) continue;
    const Index seed = seeds[r];
    if (seed < 0 || label[seed] != Index(r)) return std::nullopt;
    Index count = 1;
    reached[seed] = 1;
    stack.assign(1, seed);
    while (!stack.empty()) {
      Index f = stack.back();
      stack.pop_back();
      for (Index g : s.adjacency.neighbor[f])
        if (g >= 0 && !reached[g] && label[g] == Index(r)) {
          reached[g] = 1;
          ++count;
          stack.push_back(g);
        }
    }
    split |= count != size[r];
  }
  std::vector<Index> cut_off;
  if (split)
    for (std::size_t f = 0; f < n; ++f)
      if (touched[label[f]] && !reached[f]) cut_off.push_back(Index(f));
  return cut_off;
}

// Beyond the first few Lloyd steps, a step moves a few dozen faces of
// thousands (often none), and a flooding from the refitted proxies differs
// from the last one near those faces only. So such a step floods again the
// faces within `kLocalRings` rings of the faces the last step moved (or, after
// a teleportation, of the two regions it changed); the other
// faces keep their regions and grow them into the freed faces. Declined
// (nothing done) when that zone is over half the mesh, where a full flooding
// costs about the same, or when a region has no seed.
constexpr std::size_t kLocalRings = 3;

enum class LocalFlooding {
  unchanged,  // no face moved: the flooding would give the same partition
  flooded,
  repaired,   // flooded, and pieces cut off from their regions' seeds reassigned
  declined,   // nothing done: flood everything instead
};

LocalFlooding reflood_near(State& s, const std::vector<Index>& seeds, const std::vector<Index>& moved_faces,
                           CancelPoller& poller) {
  const std::size_t n = s.face_count();
  if (moved_faces.empty()) return LocalFlooding::unchanged;
  std::vector<char> in_zone(n, 0);
  std::vector<Index> zone = moved_faces;
  for (Index f : zone) in_zone[f] = 1;
  for (std::size_t ring = 0, begin = 0; ring < kLocalRings; ++ring) {
    const std::size_t end = zone.size();
    for (std::size_t i = begin; i < end; ++i)
      for (Index g : s.adjacency.neighbor[zone[i]])
        if (g >= 0 && !in_zone[g]) {
          in_zone[g] = 1;
          zone.push_back(g);
        }
    begin = end;
    if (2 * zone.size() > n) return LocalFlooding::declined;
  }
  // in_zone: 0 off the zone, 1 freed, 2 a source (a labelled face next to
  // the zone), 3 next to a cut-off piece (below).
  std::vector<Index> label = s.label, sources;
  for (Index f : zone) label[f] = -1;
  for (Index f : zone)
    for (Index g : s.adjacency.neighbor[f])
      if (g >= 0 && !in_zone[g]) {
        in_zone[g] = 2;
        sources.push_back(g);
      }
  flood_free_faces(s.faces, s.adjacency, seeds, sources, s.proxies, s.metric, poller, label);
  // A region can come out in pieces: its faces on two sides of the zone, the
  // zone between them taken by another. A full flooding grows each region from
  // its seed alone; here, pieces cut off from the seed go to the regions around
  // them (which may include sources a full flooding would have redrawn).
  // Rejecting such steps sent 19 of the armadillo's 20 Lloyd steps at k = 50
  // to full floodings.
  const std::optional<std::vector<Index>> cut_off = faces_cut_off(s, label, zone, seeds);
  if (!cut_off) return LocalFlooding::declined;
  if (!cut_off->empty()) {
    for (Index f : *cut_off) {
      label[f] = -1;
      if (!in_zone[f]) {
        in_zone[f] = 1;
        zone.push_back(f);
      }
    }
    std::vector<Index> around;  // the labelled neighbours of the freed faces
    for (Index f : *cut_off)
      for (Index g : s.adjacency.neighbor[f])
        if (g >= 0 && label[g] >= 0 && in_zone[g] != 3) {
          if (in_zone[g] == 0) sources.push_back(g);
          in_zone[g] = 3;
          around.push_back(g);
        }
    flood_free_faces(s.faces, s.adjacency, {}, around, s.proxies, s.metric, poller, label);
  }
  s.label = std::move(label);
  zone.insert(zone.end(), sources.begin(), sources.end());
  settle(s, std::move(zone));
  return cut_off->empty() ? LocalFlooding::flooded : LocalFlooding::repaired;
}

// The faces whose labels differ between two labellings.
std::vector<Index> moved_faces(const std::vector<Index>& before, const std::vector<Index>& after) {
  std::vector<Index> moved;
  for (std::size_t f = 0; f < after.size(); ++f)
    if (before[f] != after[f]) moved.push_back(Index(f));
  return moved;
}

struct Merge {
  Index keep = -1, remove = -1;
  double added_error = INFINITY;
};

// The adjacent pair whose merge adds the least distortion (closed form, from
// moments), among the pairs whose merge leaves every component that must keep
// two regions with two.
Merge cheapest_merge(const State& s) {
  std::vector<char> last_two;  // per region: its component has two regions and must keep them
  if (!s.keep_two.empty()) {
    std::vector<Index> region_component(s.proxies.size(), -1);
    for (std::size_t f = 0; f < s.face_count(); ++f) region_component[s.label[f]] = (*s.component)[f];
    std::vector<int> regions_in(s.keep_two.size(), 0);
    for (Index c : region_component)
      if (c >= 0) ++regions_in[c];
    last_two.assign(s.proxies.size(), 0);
    for (std::size_t r = 0; r < s.proxies.size(); ++r) {
      const Index c = region_component[r];
      last_two[r] = c >= 0 && s.keep_two[c] && regions_in[c] <= 2;
    }
  }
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
    if (!last_two.empty() && last_two[a]) continue;  // b lies in the same component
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

// Teleportation (2.3.2.7): delete the cheapest region and reinsert its proxy
// at the worst face, when the deletion costs less than half the worst region's
// error. The flooding that follows is the next Lloyd step's.
struct Teleport {
  std::vector<Index> seeds;           // of every region, to flood from next (empty: nothing moved)
  std::vector<Index> faces_to_flood;  // the merged region's and the worst region's faces
};

Teleport teleport(State& s) {
  if (s.proxies.size() < 2) return {};
  Merge m = cheapest_merge(s);
  if (m.keep < 0) return {};
  double worst = *std::max_element(s.region_error.begin(), s.region_error.end());
  if (!(m.added_error < 0.5 * worst)) return {};
  const std::vector<Index> label_before = s.label;
  const std::vector<Proxy> proxies_before = s.proxies;
  apply_merge(s, m);
  const std::size_t merged_count = s.proxies.size();
  Teleport t;
  t.seeds = insert_proxies(s, 1);
  if (s.proxies.size() == merged_count) {  // no face to reinsert the proxy at: undo the merge
    s.label = label_before;
    s.proxies = proxies_before;
    fit_and_measure(s);
    return {};
  }
  const Index merged = m.keep, split = s.label[t.seeds.back()];
  for (std::size_t f = 0; f < s.face_count(); ++f)
    if (s.label[f] == merged || s.label[f] == split) t.faces_to_flood.push_back(Index(f));
  return t;
}

// A closed component covered by a single region has no region boundary, so
// the meshing has nothing to build it from. On a mesh of several components,
// insertion by error seldom reaches a small closed part beside large ones
// (its error is small because its area is), so each closed component gets a
// second proxy at its worst face up front, and merges (teleportation) keep
// two there, whenever k leaves room for two per closed component. Under a
// tolerance the same holds for a single closed component (one region may
// meet a coarse tolerance); with k, a single component needs no rule: k >= 2
// proxies all land on it.
void keep_two_regions(State& s, const std::vector<Index>& component, std::size_t component_count,
                      const PartitionOptions& options, std::vector<Index>& seeds, CancelPoller& poller) {
  if (component_count < 2 && options.proxies) return;
  std::vector<char> closed(component_count, 1);
  for (std::size_t f = 0; f < s.face_count(); ++f)
    for (Index g : s.adjacency.neighbor[f])
      if (g < 0) closed[component[f]] = 0;
  const auto closed_count = std::size_t(std::count(closed.begin(), closed.end(), 1));
  if (closed_count == 0 || (options.proxies && *options.proxies < component_count + closed_count)) return;
  std::vector<Index> worst(component_count, -1);
  for (std::size_t f = 0; f < s.face_count(); ++f) {
    const Index c = component[f];
    if (!closed[c] || Index(f) == seeds[c]) continue;
    if (worst[c] < 0 || s.face_error_cache[f] > s.face_error_cache[worst[c]]) worst[c] = Index(f);
  }
  for (std::size_t c = 0; c < component_count; ++c)
    if (closed[c] && worst[c] >= 0) {
      seeds.push_back(worst[c]);
      s.proxies.push_back({s.faces.centroid[worst[c]], s.faces.normal[worst[c]]});
    }
  reflood(s, seeds, poller);
  s.component = &component;
  s.keep_two = std::move(closed);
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
  flood_free_faces(faces, adjacency, seeds, {}, proxies, metric, poller, label);
  return label;
}

Partition partition_mesh(const FaceGeometry& faces, const TriangleAdjacency& adjacency,
                         const std::vector<Index>& component, std::size_t component_count, double bbox_diagonal,
                         const PartitionOptions& options, Progress& progress) {
  CancelPoller poller(progress);
  const std::size_t face_count = faces.area.size();
  const double total_area = std::accumulate(faces.area.begin(), faces.area.end(), 0.0);
  State s{.faces = faces, .adjacency = adjacency, .metric = options.metric, .boundary_passes = options.boundary_refinement_passes};
  auto normalized = [&] { return normalize(s.energy, total_area, bbox_diagonal, options.metric); };

  // One proxy per connected component, seeded at its first face.
  std::vector<Index> seeds(component_count, -1);
  for (std::size_t f = 0; f < face_count; ++f)
    if (seeds[component[f]] < 0) seeds[component[f]] = Index(f);
  for (Index f : seeds) s.proxies.push_back({faces.centroid[f], faces.normal[f]});
  reflood(s, seeds, poller);
  keep_two_regions(s, component, component_count, options, seeds, poller);

  std::vector<Index> moved(face_count);  // the faces the last flooding moved to another region (at first: all)
  std::iota(moved.begin(), moved.end(), Index(0));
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
    std::vector<Index> label_before = s.label;
    reflood(s, insert_proxies(s, batch), poller);
    moved = moved_faces(label_before, s.label);
    if (s.proxies.size() == before) break;  // nothing left to split
    // The last round settles longer: its partition is what Lloyd starts from.
    // Early rounds, under a quarter of the target, get no relaxation: the
    // next rounds' floodings redraw their regions anyway. They had two (one
    // under k / 16), 16% of the elephant's instructions at k = 200; without
    // them the bench models' energies moved by -49% to +10%, all below CGAL's.
    const bool early = options.proxies && s.proxies.size() * 4 < *options.proxies;
    const int relaxations = target_reached() ? 3 * options.seeding_relaxations : early ? 0 : options.seeding_relaxations;
    for (int relaxation = 0; relaxation < relaxations; ++relaxation) {
      // Full floodings: these steps move too many faces for a local one to pay.
      double previous = s.energy;
      std::vector<Index> saved_label = s.label;
      reflood(s, best_seeds(s), poller);
      moved = moved_faces(saved_label, s.label);
      if (!(s.energy < previous * (1 - 1e-3))) break;
    }
    progress.report("seeding", 0.3 * std::min(1.0, double(s.proxies.size()) / double(options.proxies.value_or(2 * s.proxies.size()))),
                    {{"proxies", double(s.proxies.size())}, {"energy", s.energy}});
  }

  // Lloyd iterations. Flooding does not guarantee descent: a step that raises
  // the energy is undone and counts as settled. A settled partition gets a
  // teleportation attempt (as do regular intervals); when none is worth it, stop.
  // A teleportation is followed by a flooding that counts as the next
  // iteration; that flooding is kept even when the energy rose, since the
  // teleported proxy takes a few Lloyd steps to pay (the best partition seen is
  // what is returned).
  Partition best = to_partition(s);
  std::vector<double> history{s.energy};
  int teleports = 0, iteration = 0;
  std::vector<Index> teleport_seeds;  // set: the last step teleported, flood from these
  std::vector<Index> teleported_faces;  // and flood these anew
  int local_floodings = 0, local_repairs = 0;
  auto lloyd_flood = [&](const std::vector<Index>& seeds, const std::vector<Index>& near) {
    const LocalFlooding local = options.local_lloyd ? reflood_near(s, seeds, near, poller) : LocalFlooding::declined;
    if (local == LocalFlooding::declined) reflood(s, seeds, poller);
    local_floodings += local == LocalFlooding::flooded || local == LocalFlooding::repaired;
    local_repairs += local == LocalFlooding::repaired;
  };
  for (iteration = 1; iteration <= options.max_iterations; ++iteration) {
    const double previous = s.energy;
    bool settled = false;
    if (!teleport_seeds.empty()) {
      std::vector<Index> saved_label = s.label;
      lloyd_flood(teleport_seeds, teleported_faces);
      moved = moved_faces(saved_label, s.label);
      teleport_seeds.clear();
      history.push_back(s.energy);
      ++teleports;
    } else {
      std::vector<Index> saved_label = s.label;
      std::vector<Proxy> saved_proxies = s.proxies;
      const std::vector<Index> seeds = best_seeds(s);
      lloyd_flood(seeds, moved);
      moved = moved_faces(saved_label, s.label);
      if (s.energy > previous) {
        s.label = std::move(saved_label);
        s.proxies = std::move(saved_proxies);
        fit_and_measure(s);
        settled = true;
      } else {
        history.push_back(s.energy);
        settled = previous == 0 || (previous - s.energy) / previous < options.convergence;
      }
    }
    const bool due = options.teleportation && iteration < options.max_iterations &&
                     (settled || (options.teleport_interval > 0 && iteration % options.teleport_interval == 0));
    if (due) {
      Teleport t = teleport(s);
      teleport_seeds = std::move(t.seeds);
      teleported_faces = std::move(t.faces_to_flood);
      if (!teleport_seeds.empty()) settled = false;
    }
    if (teleport_seeds.empty() && s.energy <= best.energy) best = to_partition(s);
    progress.report("lloyd", 0.3 + 0.7 * double(iteration) / double(std::max(1, options.max_iterations)),
                    {{"iteration", double(iteration)}, {"energy", s.energy}, {"proxies", double(s.proxies.size())}});
    if (settled) break;
  }
  // Polish: `polish_passes` boundary passes on the best partition. None raises
  // the energy (moves with fixed proxies, then refitting), and all of them
  // cost a fraction of a flooding.
  if (options.polish_passes > 0) {
    s.label = best.face_label;
    s.proxies = best.proxies;
    accumulate_moments(s);
    std::vector<Index> boundary_faces;
    for (int pass = 0; pass < options.polish_passes; ++pass) {
      if (refine_boundaries(s, boundary_faces, true) == 0) break;
      fit_proxies(s);
    }
    measure(s);
    if (s.energy < best.energy) {
      best = to_partition(s);
      history.push_back(s.energy);
    }
  }
  best.energy_per_iteration = std::move(history);
  best.iterations = std::min(iteration, options.max_iterations);
  best.teleports = teleports;
  best.local_floodings = local_floodings;
  best.local_repairs = local_repairs;
  best.normalized_energy = normalize(best.energy, total_area, bbox_diagonal, options.metric);
  return best;
}

}  // namespace varimesh::approximate
