#include "approximate/fitting.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <tbb/parallel_for.h>

#include "mesh/distance.h"
#include "mesh/vector_math.h"

namespace varimesh::approximate {
namespace {

// Rounds of each kind: first the quadric placement, then the moves along
// the normals; each kept only while the farthest sample gets nearer.
constexpr int kMaxQuadricRounds = 3;
constexpr int kMaxNormalRounds = 3;
// The quadric placement's pull towards the vertex's position, as a fraction
// of the quadric's trace: keeps it well posed on flat parts (one plane) and
// along creases (two).
constexpr double kQuadricPull = 0.05;
// Each output face is sampled on a barycentric grid of this many divisions
// (15 points): where the output strays from the input.
constexpr int kOutputDivisions = 4;
constexpr int kGridPoints = (kOutputDivisions + 1) * (kOutputDivisions + 2) / 2;
// A sample counts for the corners of its face whose barycentric weight is at
// least this: the vertex that moves it most, or one of two or three.
constexpr double kMinWeight = 0.25;
// A move is at most this fraction of the vertex's shortest edge. The corners
// of a face the moves would turn by more than 60 degrees, or squeeze to a
// height under kMinShape of its longest edge (as in the economy), stay.
constexpr double kMaxMoveOfEdge = 0.25;
constexpr double kMinNormalCosine = 0.5;
constexpr double kMinShape = 1e-4;
// An input with this many times the output's faces (about four input edges
// to an output edge) is sampled by its vertices alone: the centroids and
// edge middles would triple the queries (the bunny subdivided to 1.1M faces,
// k = 2000: the stage 22 s → 8.3 s) where the vertices are already dense.
constexpr double kDenseInput = 16;
// Closest-point queries run in parallel in blocks of this many, with a
// cancellation check between blocks.
constexpr std::size_t kQueryBlock = 1 << 14;

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// The input's vertices (those a face uses), face centroids and edge middles,
// each with the input faces it lies on (faces[start[s] .. start[s + 1])).
// Against one output face the signed distance is linear over an input face,
// so the corners would do; the others catch where the nearest output face
// changes. `vertices_only`: the vertices alone (see kDenseInput).
struct InputSamples {
  std::vector<Point3> points;
  std::vector<std::size_t> start{0};
  std::vector<Index> faces;
};

InputSamples input_samples(const TriangleMesh& input, const TriangleAdjacency& adjacency, bool vertices_only) {
  InputSamples out;
  auto add_sample = [&](const Point3& p, const Index* first, const Index* last) {
    out.points.push_back(p);
    out.faces.insert(out.faces.end(), first, last);
    out.start.push_back(out.faces.size());
  };
  for (std::size_t v = 0; v < input.positions.size(); ++v) {
    const Index* fan = adjacency.vertex_faces.data();
    if (adjacency.vertex_start[v] < adjacency.vertex_start[v + 1])
      add_sample(input.positions[v], fan + adjacency.vertex_start[v], fan + adjacency.vertex_start[v + 1]);
  }
  if (vertices_only) return out;
  for (std::size_t f = 0; f < input.triangles.size(); ++f) {
    const auto& t = input.triangles[f];
    const Index face = Index(f);
    add_sample(scale(add(add(input.positions[t[0]], input.positions[t[1]]), input.positions[t[2]]), 1.0 / 3), &face, &face + 1);
  }
  for (std::size_t f = 0; f < input.triangles.size(); ++f) {
    const auto& t = input.triangles[f];
    for (int i = 0; i < 3; ++i) {
      const Index across = adjacency.neighbor[f][i];
      if (across >= 0 && across < Index(f)) continue;  // listed from the other side
      const Index sides[2] = {Index(f), across};
      add_sample(scale(add(input.positions[t[i]], input.positions[t[(i + 1) % 3]]), 0.5), sides, sides + (across >= 0 ? 2 : 1));
    }
  }
  return out;
}

// Where a sample lies against the surface it was matched to.
struct SampleHit {
  Index face = -1;                 // the nearest output face
  std::array<double, 3> weight{};  // of its corners at the nearest point
  double offset = 0;               // signed, along that face's normal: positive where the input lies outside
  double distance = 0;             // to the nearest point (at an edge or corner, more than |offset|)
};

// Per output vertex, the most positive and most negative offset of the
// samples it counts; the farthest distance of all samples; and the input
// samples' hits.
struct Deviations {
  std::vector<double> above, below;
  double farthest = 0;
  std::vector<SampleHit> input_hits;
};

// Per sample, the face it came nearest to in the last measurement: a
// starting point for the next (the faces stay, their corners move a little).
struct NearestFaces {
  std::vector<Index> of_input_sample, of_output_point;
};

std::array<double, 3> barycentric(const Point3& p, const Point3& a, const Point3& b, const Point3& c) {
  const Vector3 ab = sub(b, a), ac = sub(c, a), ap = sub(p, a);
  const double d00 = dot(ab, ab), d01 = dot(ab, ac), d11 = dot(ac, ac), d20 = dot(ap, ab), d21 = dot(ap, ac);
  const double denominator = d00 * d11 - d01 * d01;
  if (!(denominator > 0)) return {1.0 / 3, 1.0 / 3, 1.0 / 3};
  const double v = (d11 * d20 - d01 * d21) / denominator, w = (d00 * d21 - d01 * d20) / denominator;
  return {1 - v - w, v, w};
}

// Twice the area, along the normal, of triangle t with corners `at`.
Vector3 face_normal(const std::vector<Point3>& at, const std::array<Index, 3>& t) {
  return cross(sub(at[t[1]], at[t[0]]), sub(at[t[2]], at[t[0]]));
}
Vector3 face_normal(const TriangleMesh& m, const std::array<Index, 3>& t) { return face_normal(m.positions, t); }

double longest_edge(const std::vector<Point3>& at, const std::array<Index, 3>& t) {
  return std::max({norm(sub(at[t[1]], at[t[0]])), norm(sub(at[t[2]], at[t[1]])), norm(sub(at[t[0]], at[t[2]]))});
}

std::array<double, 3> grid_weight(int i, int j) {
  return {1 - double(i + j) / kOutputDivisions, double(i) / kOutputDivisions, double(j) / kOutputDivisions};
}

// Runs body(i) for i in [0, n) in parallel blocks, checking for cancellation
// between them.
template <typename Body>
void blocked_parallel_for(std::size_t n, const Progress& progress, Body&& body) {
  for (std::size_t begin = 0; begin < n; begin += kQueryBlock) {
    progress.check_cancelled();
    tbb::parallel_for(begin, std::min(n, begin + kQueryBlock), body);
  }
}

// The input samples against the output (nearest output point) and a grid
// on every output face against the input (nearest input point).
Deviations measure(const TriangleMesh& output, const InputSamples& samples, const ClosestPoints& input_surface,
                   NearestFaces& near, const Progress& progress) {
  std::vector<Vector3> normal(output.triangles.size());
  for (std::size_t f = 0; f < output.triangles.size(); ++f) normal[f] = normalized(face_normal(output, output.triangles[f]), {0, 0, 0});
  const ClosestPoints output_surface(output);
  const std::vector<Point3>& points = samples.points;
  std::vector<SampleHit> from_input(points.size());
  near.of_input_sample.resize(points.size(), -1);
  blocked_parallel_for(points.size(), progress, [&](std::size_t s) {
    Index& hint = near.of_input_sample[s];
    const ClosestPoints::Hit h = hint >= 0 ? output_surface(points[s], hint) : output_surface(points[s]);
    hint = h.face;
    if (h.face < 0) return;
    const auto& t = output.triangles[h.face];
    const Vector3 gap = sub(points[s], h.point);
    from_input[s] = {h.face, barycentric(h.point, output.positions[t[0]], output.positions[t[1]], output.positions[t[2]]),
                     dot(gap, normal[h.face]), norm(gap)};
  });
  std::vector<std::array<SampleHit, kGridPoints>> from_output(output.triangles.size());
  near.of_output_point.resize(output.triangles.size() * kGridPoints, -1);
  blocked_parallel_for(output.triangles.size(), progress, [&](std::size_t f) {
    const auto& t = output.triangles[f];
    const Point3& a = output.positions[t[0]];
    const Vector3 ab = sub(output.positions[t[1]], a), ac = sub(output.positions[t[2]], a);
    int k = 0;
    for (int i = 0; i <= kOutputDivisions; ++i)
      for (int j = 0; i + j <= kOutputDivisions; ++j, ++k) {
        const Point3 q = add(a, add(scale(ab, double(i) / kOutputDivisions), scale(ac, double(j) / kOutputDivisions)));
        Index& hint = near.of_output_point[f * kGridPoints + std::size_t(k)];
        const ClosestPoints::Hit h = hint >= 0 ? input_surface(q, hint) : input_surface(q);
        hint = h.face;
        const Vector3 gap = sub(h.point, q);
        from_output[f][k] = {Index(f), grid_weight(i, j), dot(gap, normal[f]), norm(gap)};
      }
  });

  // Serial, in a fixed order: the same result on any thread count. A face
  // without a normal (zero area) says nothing about which way to move.
  Deviations d;
  d.above.assign(output.positions.size(), -kInfinity);
  d.below.assign(output.positions.size(), kInfinity);
  auto count = [&](const SampleHit& h) {
    d.farthest = std::max(d.farthest, h.distance);
    if (normal[h.face] == Vector3{0, 0, 0}) return;
    const auto& t = output.triangles[h.face];
    for (int i = 0; i < 3; ++i)
      if (h.weight[i] >= kMinWeight) {
        d.above[t[i]] = std::max(d.above[t[i]], h.offset);
        d.below[t[i]] = std::min(d.below[t[i]], h.offset);
      }
  };
  for (const SampleHit& h : from_input)
    if (h.face >= 0) count(h);
  for (const auto& grid : from_output)
    for (const SampleHit& h : grid) count(h);
  d.input_hits = std::move(from_input);
  return d;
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

// The input faces' unit normals, and their weights in the quadrics: each
// face's area, spread over its seven samples (corners, edge middles and
// centroid).
struct InputPlanes {
  std::vector<Vector3> normal;
  std::vector<double> weight;
};

InputPlanes input_planes(const TriangleMesh& input) {
  InputPlanes planes;
  planes.normal.resize(input.triangles.size());
  planes.weight.resize(input.triangles.size());
  for (std::size_t f = 0; f < input.triangles.size(); ++f) {
    const Vector3 c = face_normal(input, input.triangles[f]);
    planes.normal[f] = normalized(c, {0, 0, 0});
    planes.weight[f] = 0.5 * norm(c) / 7;
  }
  return planes;
}

// Each vertex moved to the point nearest the planes of the input faces its
// samples lie on (weighted as InputPlanes says), pulled towards where it is by
// kQuadricPull of the quadric's trace: the placement of Garland-Heckbert
// simplification, with the input's planes. It can slide a vertex along the
// surface onto an input crease, which the moves along the normal cannot.
std::vector<Point3> quadric_positions(const TriangleMesh& output, const TriangleMesh& input, const InputSamples& samples,
                                      const InputPlanes& planes, const Deviations& d) {
  const std::size_t n = output.positions.size();
  std::vector<Eigen::Matrix3d> quadric(n, Eigen::Matrix3d::Zero());
  std::vector<Eigen::Vector3d> pull(n, Eigen::Vector3d::Zero());  // Σ w n (n · (p - x)): towards the planes
  for (std::size_t s = 0; s < d.input_hits.size(); ++s) {
    const SampleHit& h = d.input_hits[s];
    if (h.face < 0) continue;
    for (int k = 0; k < 3; ++k) {
      if (h.weight[k] < kMinWeight) continue;
      const Index v = output.triangles[h.face][k];
      for (std::size_t i = samples.start[s]; i < samples.start[s + 1]; ++i) {
        const Index f = samples.faces[i];
        const Vector3& m = planes.normal[f];
        const Eigen::Vector3d normal(m[0], m[1], m[2]);
        const double offset = dot(m, sub(input.positions[input.triangles[f][0]], output.positions[v]));
        quadric[v] += planes.weight[f] * normal * normal.transpose();
        pull[v] += planes.weight[f] * offset * normal;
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
// samples' offsets, by at most kMaxMoveOfEdge of its shortest edge.
std::vector<Point3> normal_positions(const TriangleMesh& output, const Deviations& d) {
  std::vector<Vector3> normal(output.positions.size(), Vector3{0, 0, 0});
  for (const auto& t : output.triangles) {
    const Vector3 n = face_normal(output, t);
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

// Puts back the corners of every face the moves turn by more than 60
// degrees or squeeze into a needle, until none is: a sliver's corners can
// move by as much as its height. Each restore can only break the faces
// around the restored corners (`faces_of`), so those are checked again.
void keep_faces_in_shape(const TriangleMesh& before, const std::vector<std::vector<Index>>& faces_of, std::vector<Point3>& after,
                         const Progress& progress) {
  auto broken = [&](const std::array<Index, 3>& t) {
    const Vector3 n0 = face_normal(before, t), n1 = face_normal(after, t);
    const double l0 = norm(n0), l1 = norm(n1);
    if (l0 == 0) return false;  // a degenerate face has no shape to keep
    const double longest_before = longest_edge(before.positions, t), longest = longest_edge(after, t);
    const bool was_in_shape = l0 > kMinShape * longest_before * longest_before;
    return !(dot(n0, n1) >= kMinNormalCosine * l0 * l1) || l1 == 0 || (was_in_shape && !(l1 > kMinShape * longest * longest));
  };
  std::vector<Index> pending(before.triangles.size());
  for (std::size_t f = 0; f < pending.size(); ++f) pending[f] = Index(f);
  std::size_t checks = 0;
  while (!pending.empty()) {
    const Index f = pending.back();
    pending.pop_back();
    if (++checks % kQueryBlock == 0) progress.check_cancelled();
    const auto& t = before.triangles[f];
    if (!broken(t)) continue;
    for (Index v : t) {
      if (after[v] == before.positions[v]) continue;
      after[v] = before.positions[v];
      for (Index g : faces_of[v]) pending.push_back(g);
    }
  }
}

}  // namespace

VertexFitting fit_vertices(PolygonMesh& triangles, const TriangleMesh& input, const TriangleAdjacency& adjacency,
                           Progress& progress) {
  VertexFitting result;
  if (triangles.face_count() == 0 || input.triangles.empty()) return result;
  TriangleMesh output;
  output.positions = triangles.positions;
  for (std::size_t f = 0; f < triangles.face_count(); ++f)
    output.triangles.push_back({triangles.face(f)[0], triangles.face(f)[1], triangles.face(f)[2]});
  const bool dense = double(input.triangles.size()) > kDenseInput * double(output.triangles.size());
  const InputSamples samples = input_samples(input, adjacency, dense);
  const ClosestPoints input_surface(input);
  const InputPlanes planes = input_planes(input);
  std::vector<std::vector<Index>> faces_of(output.positions.size());
  for (std::size_t f = 0; f < output.triangles.size(); ++f)
    for (Index v : output.triangles[f]) faces_of[v].push_back(Index(f));
  // Distances are reported as fractions of the diagonal, as the job's
  // statistics give them.
  const double diagonal = std::max(bounding_box_diagonal(input.positions), std::numeric_limits<double>::min());
  NearestFaces near;
  Deviations current = measure(output, samples, input_surface, near, progress);
  result.distance_before = current.farthest / diagonal;
  // One round of `move`: kept when the farthest sample gets nearer.
  auto try_round = [&](auto&& move) {
    std::vector<Point3> moved = move();
    keep_faces_in_shape(output, faces_of, moved, progress);
    TriangleMesh candidate;
    candidate.positions = std::move(moved);
    candidate.triangles = output.triangles;
    NearestFaces near_candidate = near;
    Deviations next = measure(candidate, samples, input_surface, near_candidate, progress);
    if (!(next.farthest < current.farthest)) return false;
    output.positions = std::move(candidate.positions);
    current = std::move(next);
    near = std::move(near_candidate);
    return true;
  };
  const double rounds = kMaxQuadricRounds + kMaxNormalRounds;
  for (int round = 0; round < kMaxQuadricRounds; ++round) {
    progress.report("fitting", round / rounds, {{"quadric_round", double(round + 1)}, {"distance", current.farthest / diagonal}});
    if (!try_round([&] { return quadric_positions(output, input, samples, planes, current); })) break;
    ++result.quadric_rounds;
  }
  for (int round = 0; round < kMaxNormalRounds; ++round) {
    progress.report("fitting", (kMaxQuadricRounds + round) / rounds,
                    {{"normal_round", double(round + 1)}, {"distance", current.farthest / diagonal}});
    if (!try_round([&] { return normal_positions(output, current); })) break;
    ++result.normal_rounds;
  }
  result.distance_after = current.farthest / diagonal;
  triangles.positions = std::move(output.positions);
  return result;
}

}  // namespace varimesh::approximate
