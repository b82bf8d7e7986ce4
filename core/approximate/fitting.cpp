#include "approximate/fitting.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <initializer_list>
#include <limits>

#include "common/parallel.h"
#include "mesh/distance.h"
#include "mesh/vector_math.h"

namespace varimesh::approximate {
namespace {

// Rounds of each kind: first the quadric placement, then the moves along
// the normals; each kept only while the farthest sample gets nearer.
constexpr int kMaxQuadricRounds = 3;
constexpr int kMaxRounds = 3;
// The quadric placement's pull towards the vertex's position, as a fraction
// of the quadric's trace: keeps it well posed on flat parts (one plane) and
// along creases (two).
constexpr double kQuadricPull = 0.05;
// Each output face is sampled on a barycentric grid of this many divisions
// (15 points): where the output strays from the input.
constexpr int kOutputDivisions = 4;
// A sample counts for the corners of its face whose barycentric weight is at
// least this: the vertex that moves it most, or one of two or three.
constexpr double kMinWeight = 0.25;
// A move is at most this fraction of the vertex's shortest edge, and the
// corners of a face the moves would turn by more than 60 degrees stay.
constexpr double kMaxMoveOfEdge = 0.25;
constexpr double kMinNormalCosine = 0.5;
constexpr std::size_t kParallelSamples = 2000;

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// The input's vertices, face centroids and edge middles, each with the input
// faces it lies on (CSR: faces[start[s] .. start[s + 1])). Against one output
// face the signed distance is linear over an input face, so the corners
// would do; the others catch where the nearest output face changes.
struct InputSamples {
  std::vector<Point3> points;
  std::vector<std::size_t> start{0};
  std::vector<Index> faces;
};

InputSamples input_samples(const TriangleMesh& input) {
  InputSamples out;
  const std::size_t n = input.positions.size();
  // Vertices first, with their fans.
  std::vector<std::size_t> fan_start(n + 1, 0);
  for (const auto& t : input.triangles)
    for (Index v : t) ++fan_start[std::size_t(v) + 1];
  for (std::size_t v = 0; v < n; ++v) fan_start[v + 1] += fan_start[v];
  std::vector<Index> fan(fan_start[n]);
  std::vector<std::size_t> fill(fan_start.begin(), fan_start.end() - 1);
  for (std::size_t f = 0; f < input.triangles.size(); ++f)
    for (Index v : input.triangles[f]) fan[fill[v]++] = Index(f);
  out.points = input.positions;
  out.start = std::move(fan_start);
  out.faces = std::move(fan);
  auto add_sample = [&](const Point3& p, std::initializer_list<Index> faces) {
    out.points.push_back(p);
    out.faces.insert(out.faces.end(), faces);
    out.start.push_back(out.faces.size());
  };
  for (std::size_t f = 0; f < input.triangles.size(); ++f) {
    const auto& t = input.triangles[f];
    add_sample(scale(add(add(input.positions[t[0]], input.positions[t[1]]), input.positions[t[2]]), 1.0 / 3), {Index(f)});
  }
  // Each edge once, with the faces on both sides (one on a border).
  std::vector<std::pair<std::pair<Index, Index>, Index>> edges;
  for (std::size_t f = 0; f < input.triangles.size(); ++f)
    for (int i = 0; i < 3; ++i) edges.push_back({std::minmax(input.triangles[f][i], input.triangles[f][(i + 1) % 3]), Index(f)});
  std::sort(edges.begin(), edges.end());
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i + 1;
    while (j < edges.size() && edges[j].first == edges[i].first) ++j;
    const auto [a, b] = edges[i].first;
    const Point3 middle = scale(add(input.positions[a], input.positions[b]), 0.5);
    if (j - i == 2) add_sample(middle, {edges[i].second, edges[i + 1].second});
    else add_sample(middle, {edges[i].second});  // a border (or a non-manifold edge, which the checks refuse)
    i = j;
  }
  return out;
}

// Per output vertex, the most positive and most negative signed distance
// (along the output face's normal: positive where the input lies outside)
// of the samples it counts; and the farthest sample of all.
struct SampleHit {
  Index face = -1;                  // the nearest output face
  std::array<double, 3> weight{};   // of its corners at the nearest point
  double distance = 0;              // signed, along that face's normal
};
struct Deviations {
  std::vector<double> above, below;
  double farthest = 0;
  std::vector<SampleHit> input_hits;  // per input sample
};

std::array<double, 3> barycentric(const Point3& p, const Point3& a, const Point3& b, const Point3& c) {
  const Vector3 ab = sub(b, a), ac = sub(c, a), ap = sub(p, a);
  const double d00 = dot(ab, ab), d01 = dot(ab, ac), d11 = dot(ac, ac), d20 = dot(ap, ab), d21 = dot(ap, ac);
  const double denominator = d00 * d11 - d01 * d01;
  if (!(denominator > 0)) return {1.0 / 3, 1.0 / 3, 1.0 / 3};
  const double v = (d11 * d20 - d01 * d21) / denominator, w = (d00 * d21 - d01 * d20) / denominator;
  return {1 - v - w, v, w};
}

std::vector<Vector3> unit_face_normals(const TriangleMesh& m) {
  std::vector<Vector3> normals(m.triangles.size());
  for (std::size_t f = 0; f < m.triangles.size(); ++f) {
    const auto& t = m.triangles[f];
    normals[f] = normalized(cross(sub(m.positions[t[1]], m.positions[t[0]]), sub(m.positions[t[2]], m.positions[t[0]])), {0, 0, 0});
  }
  return normals;
}

// Per vertex, the length of its shortest edge.
std::vector<double> shortest_edges(const TriangleMesh& m) {
  std::vector<double> shortest(m.positions.size(), kInfinity);
  for (const auto& t : m.triangles)
    for (int i = 0; i < 3; ++i) {
      const double edge = norm(sub(m.positions[t[(i + 1) % 3]], m.positions[t[i]]));
      shortest[t[i]] = std::min(shortest[t[i]], edge);
      shortest[t[(i + 1) % 3]] = std::min(shortest[t[(i + 1) % 3]], edge);
    }
  return shortest;
}

// The signed distances of the input samples from the output (nearest output
// point) and of the output's grid points from the input (nearest input point).
// `near`: per sample the face it came nearest to in the last call, a starting
// point for the next (the faces stay, their corners move a little); empty
// at first.
struct NearestFaces {
  std::vector<Index> of_input_sample, of_output_point;
};

Deviations measure(const TriangleMesh& output, const std::vector<Point3>& samples, const ClosestPoints& input_surface,
                   NearestFaces& near) {
  // (samples: the points of InputSamples)
  const std::vector<Vector3> normal = unit_face_normals(output);
  using Hit = SampleHit;
  const ClosestPoints output_surface(output);
  std::vector<Hit> from_input(samples.size());
  near.of_input_sample.resize(samples.size(), -1);
  parallel_for_if(samples.size() >= kParallelSamples, samples.size(), [&](std::size_t s) {
    Index& hint = near.of_input_sample[s];
    const ClosestPoints::Hit h = hint >= 0 ? output_surface(samples[s], hint) : output_surface(samples[s]);
    hint = h.face;
    if (h.face < 0) return;
    const auto& t = output.triangles[h.face];
    from_input[s] = {h.face, barycentric(h.point, output.positions[t[0]], output.positions[t[1]], output.positions[t[2]]),
                     dot(sub(samples[s], h.point), normal[h.face])};
  });
  constexpr int kGridPoints = (kOutputDivisions + 1) * (kOutputDivisions + 2) / 2;
  std::vector<std::array<double, kGridPoints>> from_output(output.triangles.size());
  near.of_output_point.resize(output.triangles.size() * kGridPoints, -1);
  parallel_for_if(output.triangles.size() * kGridPoints >= kParallelSamples, output.triangles.size(), [&](std::size_t f) {
    const auto& t = output.triangles[f];
    int k = 0;
    for (int i = 0; i <= kOutputDivisions; ++i)
      for (int j = 0; i + j <= kOutputDivisions; ++j, ++k) {
        const double u = double(i) / kOutputDivisions, v = double(j) / kOutputDivisions;
        const Point3& a = output.positions[t[0]];
        const Point3 q = add(a, add(scale(sub(output.positions[t[1]], a), u), scale(sub(output.positions[t[2]], a), v)));
        Index& hint = near.of_output_point[f * kGridPoints + std::size_t(k)];
        const ClosestPoints::Hit h = hint >= 0 ? input_surface(q, hint) : input_surface(q);
        hint = h.face;
        from_output[f][k] = dot(sub(h.point, q), normal[f]);
      }
  });

  // Serial, in a fixed order: the same result on any thread count.
  Deviations d;
  d.above.assign(output.positions.size(), -kInfinity);
  d.below.assign(output.positions.size(), kInfinity);
  auto count = [&](Index f, const std::array<double, 3>& weight, double distance) {
    const auto& t = output.triangles[f];
    for (int i = 0; i < 3; ++i)
      if (weight[i] >= kMinWeight) {
        d.above[t[i]] = std::max(d.above[t[i]], distance);
        d.below[t[i]] = std::min(d.below[t[i]], distance);
      }
    d.farthest = std::max(d.farthest, std::abs(distance));
  };
  for (const Hit& h : from_input)
    if (h.face >= 0) count(h.face, h.weight, h.distance);
  d.input_hits = std::move(from_input);
  for (std::size_t f = 0; f < output.triangles.size(); ++f) {
    int k = 0;
    for (int i = 0; i <= kOutputDivisions; ++i)
      for (int j = 0; i + j <= kOutputDivisions; ++j, ++k)
        count(Index(f), {1 - double(i + j) / kOutputDivisions, double(i) / kOutputDivisions, double(j) / kOutputDivisions},
              from_output[f][k]);
  }
  return d;
}

// Each vertex moved to the point nearest the planes of the input faces its
// samples lie on (each face weighted by its area, spread over seven samples:
// corners, edge middles and centroid), pulled towards where it is by
// kQuadricPull of the quadric's trace: the placement of Garland-Heckbert
// simplification, with the input's planes. It can slide a vertex along the
// surface onto an input crease, which the moves along the normal cannot.
std::vector<Point3> quadric_positions(const TriangleMesh& output, const TriangleMesh& input, const InputSamples& samples,
                                      const Deviations& d) {
  const std::size_t n = output.positions.size();
  std::vector<Eigen::Matrix3d> quadric(n, Eigen::Matrix3d::Zero());
  std::vector<Eigen::Vector3d> pull(n, Eigen::Vector3d::Zero());  // Σ w n (n · (p - x)): towards the planes
  std::vector<Vector3> face_normal(input.triangles.size());
  std::vector<double> face_weight(input.triangles.size());
  for (std::size_t f = 0; f < input.triangles.size(); ++f) {
    const auto& t = input.triangles[f];
    const Vector3 c = cross(sub(input.positions[t[1]], input.positions[t[0]]), sub(input.positions[t[2]], input.positions[t[0]]));
    face_normal[f] = normalized(c, {0, 0, 0});
    face_weight[f] = 0.5 * norm(c) / 7;
  }
  for (std::size_t s = 0; s < d.input_hits.size(); ++s) {
    const SampleHit& h = d.input_hits[s];
    if (h.face < 0) continue;
    for (int k = 0; k < 3; ++k) {
      if (h.weight[k] < kMinWeight) continue;
      const Index v = output.triangles[h.face][k];
      for (std::size_t i = samples.start[s]; i < samples.start[s + 1]; ++i) {
        const Index f = samples.faces[i];
        const Vector3& m = face_normal[f];
        const Eigen::Vector3d normal(m[0], m[1], m[2]);
        const double offset = dot(m, sub(input.positions[input.triangles[f][0]], output.positions[v]));
        quadric[v] += face_weight[f] * normal * normal.transpose();
        pull[v] += face_weight[f] * offset * normal;
      }
    }
  }
  const std::vector<double> shortest = shortest_edges(output);
  std::vector<Point3> moved = output.positions;
  for (std::size_t v = 0; v < n; ++v) {
    const double trace = quadric[v].trace();
    if (!(trace > 0)) continue;
    const Eigen::Vector3d step = (quadric[v] + kQuadricPull * trace * Eigen::Matrix3d::Identity()).ldlt().solve(pull[v]);
    const double length = step.norm(), bound = kMaxMoveOfEdge * shortest[v];
    if (!std::isfinite(length) || length == 0) continue;
    const double scaled = std::min(1.0, bound / length);
    moved[v] = add(moved[v], Vector3{step[0] * scaled, step[1] * scaled, step[2] * scaled});
  }
  return moved;
}

// Each vertex moved along its (area-weighted) normal to the middle of its
// samples' signed distances, by at most kMaxMoveOfEdge of its shortest edge.
std::vector<Point3> moved_positions(const TriangleMesh& output, const Deviations& d) {
  std::vector<Vector3> normal(output.positions.size(), Vector3{0, 0, 0});
  for (const auto& t : output.triangles) {
    const Vector3 n = cross(sub(output.positions[t[1]], output.positions[t[0]]), sub(output.positions[t[2]], output.positions[t[0]]));
    for (int i = 0; i < 3; ++i) normal[t[i]] = add(normal[t[i]], n);
  }
  const std::vector<double> shortest = shortest_edges(output);
  std::vector<Point3> moved = output.positions;
  for (std::size_t v = 0; v < moved.size(); ++v) {
    if (!(d.above[v] >= d.below[v])) continue;  // no sample counts for it
    const Vector3 n = normalized(normal[v], {0, 0, 0});
    const double bound = kMaxMoveOfEdge * shortest[v];
    const double step = std::clamp(0.5 * (d.above[v] + d.below[v]), -bound, bound);
    if (std::isfinite(step)) moved[v] = add(moved[v], scale(n, step));
  }
  return moved;
}

// Puts back the vertices of every face that the moves turn by more than 60
// degrees (or flatten), until none does: a sliver's corners can move by as
// much as its height.
void keep_faces_turning_little(const TriangleMesh& before, std::vector<Point3>& after) {
  auto turns = [&](const std::array<Index, 3>& t) {
    const Vector3 n0 = cross(sub(before.positions[t[1]], before.positions[t[0]]), sub(before.positions[t[2]], before.positions[t[0]]));
    const Vector3 n1 = cross(sub(after[t[1]], after[t[0]]), sub(after[t[2]], after[t[0]]));
    const double l0 = norm(n0), l1 = norm(n1);
    if (l0 == 0) return false;  // a degenerate face has no way to keep
    return l1 == 0 || !(dot(n0, n1) >= kMinNormalCosine * l0 * l1);
  };
  for (bool restored = true; restored;) {
    restored = false;
    for (const auto& t : before.triangles)
      if (turns(t)) {
        for (Index v : t) after[v] = before.positions[v];
        restored = true;
      }
  }
}

}  // namespace

VertexFitting fit_vertices(PolygonMesh& triangles, const TriangleMesh& input, Progress& progress) {
  VertexFitting result;
  if (triangles.face_count() == 0 || input.triangles.empty()) return result;
  TriangleMesh output;
  output.positions = triangles.positions;
  for (std::size_t f = 0; f < triangles.face_count(); ++f)
    output.triangles.push_back({triangles.face(f)[0], triangles.face(f)[1], triangles.face(f)[2]});
  const InputSamples samples = input_samples(input);
  const ClosestPoints input_surface(input);
  NearestFaces near;
  Deviations current = measure(output, samples.points, input_surface, near);
  result.distance_before = current.farthest;
  // One round of `move`: kept when the farthest sample gets nearer.
  auto try_round = [&](auto&& move) {
    progress.check_cancelled();
    std::vector<Point3> moved = move();
    keep_faces_turning_little(output, moved);
    TriangleMesh candidate;
    candidate.positions = std::move(moved);
    candidate.triangles = output.triangles;
    NearestFaces near_candidate = near;
    Deviations next = measure(candidate, samples.points, input_surface, near_candidate);
    if (!(next.farthest < current.farthest)) return false;
    output.positions = std::move(candidate.positions);
    current = std::move(next);
    near = std::move(near_candidate);
    return true;
  };
  for (int round = 0; round < kMaxQuadricRounds; ++round) {
    progress.report("fitting", 0.88, {{"quadric_round", double(round + 1)}, {"distance", current.farthest}});
    if (!try_round([&] { return quadric_positions(output, input, samples, current); })) break;
    ++result.quadric_rounds;
  }
  for (int round = 0; round < kMaxRounds; ++round) {
    progress.report("fitting", 0.89, {{"round", double(round + 1)}, {"distance", current.farthest}});
    if (!try_round([&] { return moved_positions(output, current); })) break;
    ++result.rounds;
  }
  result.distance_after = current.farthest;
  triangles.positions = std::move(output.positions);
  return result;
}

}  // namespace varimesh::approximate
