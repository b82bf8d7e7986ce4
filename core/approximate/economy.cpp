#include "approximate/economy.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <queue>

#include "common/parallel.h"
#include "mesh/distance.h"
#include "mesh/vector_math.h"

namespace varimesh::approximate {
namespace {

// A collapse may not turn a remaining face by more than 60 degrees, nor
// leave one whose height is under this fraction of its longest edge (twice
// the area over the longest edge squared).
constexpr double kMinNormalCosine = 0.5;
constexpr double kMinShape = 1e-4;
// Faces longer than this many tolerances get a barycentric grid of samples.
constexpr double kSampleSpacingTolerances = 32;
constexpr int kMaxSampleDivisions = 4;
// Samples are matched to their nearest output face in parallel from this
// many, and the first collapses offered from this many vertices.
constexpr std::size_t kParallelSamples = 2000;
constexpr std::size_t kParallelOffers = 500;

// Points of the input the output must stay close to: its vertices, each
// face's centroid and, on faces long against the tolerance, a barycentric
// grid (the middle of a big flat face can stray while its corners do not).
struct Samples {
  std::vector<Point3> points;
  std::vector<Index> face;  // the input face each lies on
};

Samples input_samples(const TriangleMesh& input, double tolerance) {
  Samples out;
  auto& samples = out.points;
  samples = input.positions;
  out.face.assign(input.positions.size(), -1);
  for (std::size_t f = 0; f < input.triangles.size(); ++f)
    for (Index v : input.triangles[f]) out.face[v] = Index(f);
  samples.reserve(input.positions.size() + input.triangles.size());
  for (std::size_t f = 0; f < input.triangles.size(); ++f) {
    const auto& t = input.triangles[f];
    const Point3 &a = input.positions[t[0]], &b = input.positions[t[1]], &c = input.positions[t[2]];
    const Vector3 ab = sub(b, a), ac = sub(c, a);
    samples.push_back(add(a, scale(add(ab, ac), 1.0 / 3)));
    const double longest = std::max({norm(ab), norm(ac), norm(sub(c, b))});
    // Clamped as a double: a tiny tolerance gives a quotient past any int.
    const int n = int(std::clamp(std::ceil(longest / (kSampleSpacingTolerances * tolerance)), 1.0, double(kMaxSampleDivisions)));
    for (int i = 0; i <= n && n > 1; ++i)
      for (int j = 0; i + j <= n; ++j) {
        if ((i == 0 && j == 0) || i == n || j == n) continue;  // the corners are samples already
        samples.push_back(add(a, add(scale(ab, double(i) / n), scale(ac, double(j) / n))));
      }
    out.face.resize(samples.size(), Index(f));
  }
  return out;
}

Vector3 face_normal(const Point3& a, const Point3& b, const Point3& c) { return cross(sub(b, a), sub(c, a)); }

class Economy {
 public:
  Economy(PolygonMesh& mesh, const TriangleMesh& input, double tolerance)
      : positions_(mesh.positions), label_(mesh.face_labels), input_(input), tolerance_(tolerance) {
    const std::size_t n = positions_.size();
    faces_.resize(mesh.face_count());
    for (std::size_t f = 0; f < mesh.face_count(); ++f)
      for (int i = 0; i < 3; ++i) faces_[f][i] = mesh.face(f)[i];
    dead_.assign(faces_.size(), 0);
    faces_of_.resize(n);
    for (std::size_t f = 0; f < faces_.size(); ++f)
      for (Index v : faces_[f]) faces_of_[v].push_back(Index(f));
    for (Index l : label_) {
      if (std::size_t(l) >= region_faces_.size()) region_faces_.resize(std::size_t(l) + 1, 0);
      ++region_faces_[l];
    }
    mark_fixed_vertices();
    assign_samples();
    removed_.assign(n, 0);
    version_.assign(n, 0);
    best_cost_.assign(n, kInfinity);
  }

  std::size_t run(Progress& progress) {
    // The first offers read an unchanged mesh: in parallel (a fifth to a
    // third of the stage on fandisk and the bunny), queued in vertex order.
    std::vector<Offer> offers(positions_.size());
    parallel_for_if(positions_.size() >= kParallelOffers, positions_.size(), [&](std::size_t u) { offers[u] = offer(Index(u)); });
    progress.check_cancelled();
    for (std::size_t u = 0; u < positions_.size(); ++u) queue(Index(u), offers[u]);
    std::size_t collapses = 0;
    std::vector<std::pair<Index, Index>> reassigned;
    while (!queue_.empty()) {
      const Candidate c = queue_.top();
      queue_.pop();
      if (removed_[c.from] || c.version != version_[c.from]) continue;
      if (c.to < 0) {  // a neighbour collapsed: find this vertex's collapse again
        push_best(c.from);
        continue;
      }
      if (removed_[c.to]) continue;
      reassigned.clear();
      const double cost = evaluate(c.from, c.to, &reassigned);
      if (!(cost <= tolerance_)) {
        ++version_[c.from];
        push_best(c.from);
        continue;
      }
      if (cost > c.cost) {  // the neighbourhood changed since: wait for its turn
        best_cost_[c.from] = cost;
        queue_.push({cost, c.from, c.to, c.version});
        continue;
      }
      collapse(c.from, c.to, reassigned);
      if (++collapses % 256 == 0) {
        progress.check_cancelled();
        progress.report("economy", 0.85 + 0.05 * std::min(1.0, double(collapses) / double(positions_.size())),
                        {{"vertices_removed", double(collapses)}});
      }
    }
    return collapses;
  }

  // Writes the remaining vertices and faces back.
  void compact(PolygonMesh& mesh, std::vector<Index>& anchor_vertex) const {
    std::vector<Index> index(positions_.size(), -1);
    PolygonMesh out;
    std::vector<Index> anchors;
    for (std::size_t v = 0; v < positions_.size(); ++v)
      if (!removed_[v]) {
        index[v] = Index(out.positions.size());
        out.positions.push_back(positions_[v]);
        anchors.push_back(anchor_vertex[v]);
      }
    for (std::size_t f = 0; f < faces_.size(); ++f) {
      if (dead_[f]) continue;
      const Index ids[3] = {index[faces_[f][0]], index[faces_[f][1]], index[faces_[f][2]]};
      out.add_face(ids, 3);
      out.face_labels.push_back(label_[f]);
    }
    mesh = std::move(out);
    anchor_vertex = std::move(anchors);
  }

 private:
  struct Candidate {
    double cost;
    Index from, to;  // to < 0: a neighbour collapsed, find from's collapse again
    std::uint32_t version;
    bool operator<(const Candidate& o) const { return cost > o.cost; }  // cheapest on top
  };

  // Region corners (three or more regions) and border vertices never move;
  // arc vertices (two regions) slide along their arc only.
  void mark_fixed_vertices() {
    fixed_.assign(positions_.size(), 0);
    regions_at_.assign(positions_.size(), 0);
    std::vector<Index> labels;
    for (std::size_t v = 0; v < positions_.size(); ++v) {
      labels.clear();
      for (Index f : faces_of_[v]) labels.push_back(label_[f]);
      std::sort(labels.begin(), labels.end());
      regions_at_[v] = int(std::unique(labels.begin(), labels.end()) - labels.begin());
      fixed_[v] = regions_at_[v] >= 3 || regions_at_[v] == 0;
    }
    // Border: an edge with one face.
    std::vector<std::pair<Index, Index>> edges;
    for (const auto& t : faces_)
      for (int i = 0; i < 3; ++i) edges.push_back(std::minmax(t[i], t[(i + 1) % 3]));
    std::sort(edges.begin(), edges.end());
    for (std::size_t i = 0; i < edges.size();) {
      std::size_t j = i;
      while (j < edges.size() && edges[j] == edges[i]) ++j;
      if (j - i != 2) fixed_[edges[i].first] = fixed_[edges[i].second] = 1;
      i = j;
    }
  }

  void assign_samples() {
    Samples samples = input_samples(input_, tolerance_);
    samples_ = std::move(samples.points);
    sample_face_ = std::move(samples.face);
    input_surface_ = std::make_unique<ClosestPoints>(input_);
    TriangleMesh output;
    output.positions = positions_;
    output.triangles = faces_;
    const ClosestPoints nearest(output);
    std::vector<Index> face(samples_.size(), -1);
    parallel_for_if(samples_.size() >= kParallelSamples, samples_.size(), [&](std::size_t s) { face[s] = nearest(samples_[s]).face; });
    samples_of_.resize(faces_.size());
    for (std::size_t s = 0; s < samples_.size(); ++s)
      if (face[s] >= 0) samples_of_[face[s]].push_back(Index(s));
  }

  std::vector<Index> neighbours(Index u) const {
    std::vector<Index> out;
    for (Index f : faces_of_[u])
      for (Index w : faces_[f])
        if (w != u) out.push_back(w);
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }

  bool has(Index f, Index v) const { return faces_[f][0] == v || faces_[f][1] == v || faces_[f][2] == v; }

  // Corners of face f once u has moved onto v.
  std::array<Point3, 3> moved_corners(Index f, Index u, Index v) const {
    std::array<Point3, 3> q;
    for (int i = 0; i < 3; ++i) q[i] = positions_[faces_[f][i] == u ? v : faces_[f][i]];
    return q;
  }

  // The farthest a sample of u's faces lies from the faces that replace them
  // after collapsing u onto v; infinity when the collapse is not allowed or
  // that distance reaches `bound`. `reassigned`: where each sample goes.
  double distance_after(Index u, Index v, double bound, std::vector<std::pair<Index, Index>>* reassigned) const {
    const std::vector<Index> around_u = neighbours(u), around_v = neighbours(v);
    std::size_t common = 0;
    for (std::size_t i = 0, j = 0; i < around_u.size() && j < around_v.size();) {
      if (around_u[i] == around_v[j]) ++common, ++i, ++j;
      else if (around_u[i] < around_v[j]) ++i;
      else ++j;
    }
    if (common != 2) return kInfinity;  // the link condition: the surface stays a manifold
    if (around_u.size() <= 3 && around_v.size() <= 3) return kInfinity;  // a tetrahedron would fold into a pillow
    std::vector<Index> shared, kept;
    for (Index f : faces_of_[u]) (has(f, v) ? shared : kept).push_back(f);
    if (shared.size() != 2 || kept.empty()) return kInfinity;
    if (regions_at_[u] == 2 && label_[shared[0]] == label_[shared[1]]) return kInfinity;  // off the arc
    for (Index f : shared)  // every region keeps a face
      if (region_faces_[label_[f]] <= (label_[shared[0]] == label_[shared[1]] ? 2 : 1)) return kInfinity;
    // The fan's normal, area-weighted: a reference a nearly flat face's own
    // normal (rounding noise) cannot give.
    Vector3 fan{0, 0, 0};
    for (Index f : faces_of_[u]) fan = add(fan, face_normal(positions_[faces_[f][0]], positions_[faces_[f][1]], positions_[faces_[f][2]]));
    std::vector<std::array<Point3, 3>> moved;
    for (Index f : kept) {
      moved.push_back(moved_corners(f, u, v));
      const auto& q = moved.back();
      const Vector3 before = face_normal(positions_[faces_[f][0]], positions_[faces_[f][1]], positions_[faces_[f][2]]);
      const Vector3 after = face_normal(q[0], q[1], q[2]);
      const double length_after = norm(after);
      const double longest = std::max({norm(sub(q[1], q[0])), norm(sub(q[2], q[1])), norm(sub(q[0], q[2]))});
      if (!(length_after > kMinShape * longest * longest)) return kInfinity;  // (nearly) collinear
      if (dot(after, fan) <= 0) return kInfinity;
      if (norm(before) > kMinShape * longest * longest && dot(before, after) < kMinNormalCosine * norm(before) * length_after)
        return kInfinity;
    }
    double worst = 0;
    for (Index f : faces_of_[u])
      for (Index s : samples_of_[f]) {
        double best = kInfinity;
        std::size_t best_face = 0;
        for (std::size_t k = 0; k < kept.size(); ++k) {
          const double d = distance_to_triangle(samples_[s], moved[k][0], moved[k][1], moved[k][2]);
          if (d < best) best = d, best_face = k;
          if (best <= worst && !reassigned) break;  // cannot raise the maximum
        }
        worst = std::max(worst, best);
        if (!(worst < bound)) return kInfinity;
        if (reassigned) reassigned->push_back({s, kept[best_face]});
      }
    return worst;
  }

  // Whether the faces that replace u's stay within the tolerance of the
  // input at seven points each: the middle, the edge middles, and half-way
  // from the middle to each corner (with three, the middle and the new
  // edges' middles, the bunny at k = 50 strayed to 1.3 tolerances; with
  // these, 1.1). A point within the tolerance of a sample is (samples lie on
  // the input); the others are queried, starting from a nearby sample's face.
  bool stays_near_input(Index u, Index v) const {
    Index hint = -1;
    for (Index f : faces_of_[u])
      if (!samples_of_[f].empty()) hint = sample_face_[samples_of_[f].front()];
    for (Index f : faces_of_[u]) {
      if (has(f, v)) continue;
      const auto& nearby = samples_of_[f];
      const Index start = nearby.empty() ? hint : sample_face_[nearby.front()];
      const auto q = moved_corners(f, u, v);
      const Point3 centre = scale(add(add(q[0], q[1]), q[2]), 1.0 / 3);
      for (const Point3& point : {centre, scale(add(q[0], q[1]), 0.5), scale(add(q[1], q[2]), 0.5), scale(add(q[2], q[0]), 0.5),
                                  scale(add(centre, q[0]), 0.5), scale(add(centre, q[1]), 0.5), scale(add(centre, q[2]), 0.5)}) {
        bool near_sample = false;
        for (Index s : nearby)
          if (norm(sub(samples_[s], point)) <= tolerance_) {
            near_sample = true;
            break;
          }
        if (!near_sample && norm(sub((*input_surface_)(point, start).point, point)) > tolerance_) return false;
      }
    }
    return true;
  }

  double evaluate(Index u, Index v, std::vector<std::pair<Index, Index>>* reassigned) const {
    const double d = distance_after(u, v, std::nextafter(tolerance_, kInfinity), reassigned);
    return d <= tolerance_ && stays_near_input(u, v) ? d : kInfinity;
  }

  // How far u's own point lies from the faces that replace its fan when it
  // collapses onto v: a cheap guess at the collapse's cost.
  double guess(Index u, Index v) const {
    double nearest = kInfinity;
    for (Index f : faces_of_[u]) {
      if (has(f, v)) continue;
      const auto q = moved_corners(f, u, v);
      nearest = std::min(nearest, distance_to_triangle(positions_[u], q[0], q[1], q[2]));
    }
    return nearest;
  }

  struct Offer {
    double cost = kInfinity;
    Index to = -1;  // none: u stays
  };

  // u's collapse: onto the first neighbour, by the guess, whose collapse
  // keeps the samples and the input within the tolerance. Reads only.
  Offer offer(Index u) const {
    if (fixed_[u] || removed_[u]) return {};
    std::vector<std::pair<double, Index>> targets;
    for (Index v : neighbours(u)) {
      const double g = guess(u, v);
      if (g <= tolerance_) targets.push_back({g, v});
    }
    std::sort(targets.begin(), targets.end());
    for (auto [g, v] : targets)
      if (const double cost = evaluate(u, v, nullptr); cost <= tolerance_) return {cost, v};
    return {};
  }

  void queue(Index u, const Offer& o) {
    best_cost_[u] = o.cost;
    if (o.to >= 0) queue_.push({o.cost, u, o.to, version_[u]});
  }

  void push_best(Index u) { queue(u, offer(u)); }

  void collapse(Index u, Index v, const std::vector<std::pair<Index, Index>>& reassigned) {
    const std::vector<Index> ring = neighbours(u);
    for (Index f : faces_of_[u]) {
      samples_of_[f].clear();
      if (has(f, v)) {
        dead_[f] = 1;
        --region_faces_[label_[f]];
        for (Index w : faces_[f])
          if (w != u) std::erase(faces_of_[w], f);
      } else {
        for (Index& w : faces_[f])
          if (w == u) w = v;
        faces_of_[v].push_back(f);
      }
    }
    for (auto [s, f] : reassigned) samples_of_[f].push_back(s);
    faces_of_[u].clear();
    removed_[u] = 1;
    // The ring's collapses changed. Each is found again when its last cost
    // comes up (costs mostly grow as faces merge), so a vertex whose
    // neighbours collapse several times is evaluated once.
    for (Index w : ring) {
      if (fixed_[w]) continue;
      ++version_[w];
      queue_.push({std::min(best_cost_[w], tolerance_), w, -1, version_[w]});
    }
  }

  static constexpr double kInfinity = std::numeric_limits<double>::infinity();

  std::vector<Point3>& positions_;
  const std::vector<Index>& label_;
  const TriangleMesh& input_;
  const double tolerance_;
  std::vector<std::array<Index, 3>> faces_;
  std::vector<char> dead_, fixed_, removed_;
  std::vector<int> regions_at_;     // regions around each vertex
  std::vector<std::size_t> region_faces_;  // faces of each region
  std::vector<std::vector<Index>> faces_of_, samples_of_;
  std::vector<Point3> samples_;
  std::vector<Index> sample_face_;
  std::unique_ptr<ClosestPoints> input_surface_;
  std::vector<std::uint32_t> version_;
  std::vector<double> best_cost_;  // of each vertex's queued collapse
  std::priority_queue<Candidate> queue_;
};

}  // namespace

std::size_t remove_redundant_vertices(PolygonMesh& triangles, std::vector<Index>& anchor_vertex, const TriangleMesh& input,
                                      double tolerance, Progress& progress) {
  if (triangles.face_count() == 0 || !(tolerance > 0)) return 0;
  Economy economy(triangles, input, tolerance);
  const std::size_t removed = economy.run(progress);
  economy.compact(triangles, anchor_vertex);
  return removed;
}

}  // namespace varimesh::approximate
