#include "quadrangulate/untangle.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <unordered_map>
#include <vector>

#include "mesh/distance.h"
#include "mesh/vector_math.h"

namespace varimesh::quadrangulate {
namespace {

// Corners must turn by more than this sine (about 3 degrees) to count as sound.
constexpr double kTargetSine = kSoundCornerSine;
// Edge-neighbours whose normals are more than about 135 degrees apart: one of them is folded.
constexpr double kFoldedCosine = -0.7;
// Rings of neighbours a stuck fold may recruit.
constexpr int kMaxRings = 3;

double corner_sine(const PolygonMesh& m, std::size_t f, const Vector3& unit_normal) {
  const std::size_t n = m.degree(f);
  const Index* v = m.face(f);
  double worst = 1;
  for (std::size_t i = 0; i < n; ++i) {
    const Point3& p = m.positions[v[i]];
    Vector3 to_next = sub(m.positions[v[(i + 1) % n]], p), to_previous = sub(m.positions[v[(i + n - 1) % n]], p);
    double lengths = norm(to_next) * norm(to_previous);
    worst = std::min(worst, lengths > 0 ? dot(cross(to_next, to_previous), unit_normal) / lengths : -1.0);
  }
  return worst;
}

struct Connectivity {
  std::vector<std::vector<Index>> faces_of, neighbours;  // per vertex
  std::vector<std::vector<Index>> face_neighbours;       // per face, across its edges
  std::vector<bool> fixed;                               // on the tiling's boundary
};

Connectivity connectivity(const PolygonMesh& m) {
  Connectivity c;
  const std::size_t vertices = m.positions.size();
  c.faces_of.resize(vertices);
  c.neighbours.resize(vertices);
  c.face_neighbours.resize(m.face_count());
  c.fixed.assign(vertices, false);
  std::unordered_map<std::uint64_t, std::vector<Index>> edge_faces;
  auto key = [](Index a, Index b) { return (std::uint64_t(std::min(a, b)) << 32) | std::uint64_t(std::max(a, b)); };
  for (std::size_t f = 0; f < m.face_count(); ++f) {
    const std::size_t n = m.degree(f);
    const Index* v = m.face(f);
    for (std::size_t i = 0; i < n; ++i) {
      c.faces_of[v[i]].push_back(Index(f));
      c.neighbours[v[i]].push_back(v[(i + 1) % n]);
      c.neighbours[v[(i + 1) % n]].push_back(v[i]);
      edge_faces[key(v[i], v[(i + 1) % n])].push_back(Index(f));
    }
  }
  for (auto& list : c.neighbours) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
  }
  for (const auto& [k, faces] : edge_faces) {
    if (faces.size() == 1) c.fixed[k >> 32] = c.fixed[k & 0xffffffffu] = true;
    for (Index f : faces)
      for (Index g : faces)
        if (f != g) c.face_neighbours[f].push_back(g);
  }
  return c;
}

// Faces with an unsound corner, or folded against a neighbour, judged from the
// tiling alone.
std::vector<char> bad_faces_by_shape(const PolygonMesh& m, const Connectivity& c) {
  std::vector<Vector3> unit(m.face_count());
  for (std::size_t f = 0; f < m.face_count(); ++f) unit[f] = normalized(newell_normal(m, f), {0, 0, 0});
  std::vector<char> bad(m.face_count(), 0);
  for (std::size_t f = 0; f < m.face_count(); ++f) {
    if (worst_corner_sine(m, f) <= kTargetSine) bad[f] = 1;
    for (Index g : c.face_neighbours[f])
      if (dot(unit[f], unit[g]) < kFoldedCosine) bad[f] = 1;
  }
  return bad;
}

}  // namespace

Vector3 newell_normal(const PolygonMesh& m, std::size_t f) {
  const std::size_t n = m.degree(f);
  const Index* v = m.face(f);
  Vector3 normal{0, 0, 0};
  for (std::size_t i = 0; i < n; ++i) normal = add(normal, cross(m.positions[v[i]], m.positions[v[(i + 1) % n]]));
  return normal;
}

double worst_corner_sine(const PolygonMesh& tiling, std::size_t face) {
  Vector3 normal = newell_normal(tiling, face);
  double length = norm(normal);
  if (!(length > 0)) return -1;
  return corner_sine(tiling, face, {normal[0] / length, normal[1] / length, normal[2] / length});
}

Untangling untangle_faces(PolygonMesh& tiling, const TriangleMesh& surface, const ClosestPoints* prebuilt,
                          int max_rounds) {
  Untangling result;
  const Connectivity c = connectivity(tiling);
  std::vector<char> bad = bad_faces_by_shape(tiling, c);
  if (std::count(bad.begin(), bad.end(), 1) == 0) return result;  // no closest-point tree needed

  std::optional<ClosestPoints> built;
  if (!prebuilt) built.emplace(surface);
  const ClosestPoints& closest = prebuilt ? *prebuilt : *built;
  std::vector<Vector3> surface_normal(tiling.positions.size());
  for (std::size_t v = 0; v < tiling.positions.size(); ++v) surface_normal[v] = closest(tiling.positions[v]).normal;

  // A face's score: its worst corner sine, below -1 when it faces against the
  // surface or has no area.
  auto face_score = [&](Index f) {
    Vector3 normal = newell_normal(tiling, std::size_t(f));
    double length = norm(normal);
    if (!(length > 0)) return -3.0;
    Vector3 unit{normal[0] / length, normal[1] / length, normal[2] / length};
    Vector3 reference{0, 0, 0};
    for (std::size_t i = 0; i < tiling.degree(std::size_t(f)); ++i)
      reference = add(reference, surface_normal[tiling.face(std::size_t(f))[i]]);
    if (dot(unit, reference) < 0) return -2.0;
    return corner_sine(tiling, std::size_t(f), unit);
  };
  // A vertex's score: the worst of its faces, and how many of them are bad.
  struct Score {
    double worst = 1;
    int bad = 0;
    bool better_than(const Score& o) const { return bad <= o.bad && worst > o.worst + 1e-9; }
  };
  auto vertex_score = [&](Index v) {
    Score s;
    for (Index f : c.faces_of[v]) {
      double score = face_score(f);
      s.worst = std::min(s.worst, score);
      s.bad += score <= kTargetSine;
    }
    return s;
  };
  auto count_bad = [&] {
    std::size_t count = 0;
    for (std::size_t f = 0; f < tiling.face_count(); ++f) {
      bad[f] = face_score(Index(f)) <= kTargetSine;
      count += bad[f];
    }
    return count;
  };

  std::size_t bad_count = count_bad();
  result.bad_before = bad_count;
  int rings = 0;
  for (int round = 0; round < max_rounds && bad_count > 0; ++round) {
    // The movable vertices: corners of bad faces, grown by `rings` rings.
    std::vector<char> active(tiling.positions.size(), 0);
    for (std::size_t f = 0; f < tiling.face_count(); ++f)
      if (bad[f])
        for (std::size_t i = 0; i < tiling.degree(f); ++i) active[tiling.face(f)[i]] = 1;
    for (int ring = 0; ring < rings; ++ring) {
      std::vector<char> grown = active;
      for (std::size_t v = 0; v < active.size(); ++v)
        if (active[v])
          for (Index u : c.neighbours[v]) grown[u] = 1;
      active = std::move(grown);
    }
    for (std::size_t v = 0; v < active.size(); ++v) {
      if (!active[v] || c.fixed[v] || c.neighbours[v].empty()) continue;
      const Point3 start = tiling.positions[v];
      const Vector3 start_normal = surface_normal[v];
      Point3 ring_centre{0, 0, 0}, face_centre{0, 0, 0};
      for (Index u : c.neighbours[v]) ring_centre = add(ring_centre, tiling.positions[u]);
      ring_centre = scale(ring_centre, 1.0 / double(c.neighbours[v].size()));
      for (Index f : c.faces_of[v]) {
        Point3 centroid{0, 0, 0};
        for (std::size_t i = 0; i < tiling.degree(std::size_t(f)); ++i)
          centroid = add(centroid, tiling.positions[tiling.face(std::size_t(f))[i]]);
        face_centre = add(face_centre, scale(centroid, 1.0 / double(tiling.degree(std::size_t(f)))));
      }
      face_centre = scale(face_centre, 1.0 / double(c.faces_of[v].size()));
      Score best_score = vertex_score(Index(v));
      std::optional<ClosestPoints::Hit> best;
      for (const Point3& target : {ring_centre, face_centre, scale(add(start, ring_centre), 0.5)}) {
        ClosestPoints::Hit hit = closest(target);
        tiling.positions[v] = hit.point;
        surface_normal[v] = hit.normal;
        Score score = vertex_score(Index(v));
        if (score.better_than(best_score)) {
          best_score = score;
          best = hit;
        }
        tiling.positions[v] = start;
        surface_normal[v] = start_normal;
      }
      if (best) {
        tiling.positions[v] = best->point;
        surface_normal[v] = best->normal;
        ++result.moves;
      }
    }
    std::size_t now = count_bad();
    if (now >= bad_count) rings = std::min(rings + 1, kMaxRings);
    bad_count = now;
  }
  result.bad_after = bad_count;
  return result;
}

std::size_t relax_vertices(PolygonMesh& tiling, const ClosestPoints& surface, int iterations, double feature_angle_degrees) {
  const Connectivity c = connectivity(tiling);
  std::vector<bool> fixed = c.fixed;
  const double crease_cosine = std::cos(feature_angle_degrees * std::numbers::pi / 180);
  std::vector<Vector3> unit(tiling.face_count());
  for (std::size_t f = 0; f < tiling.face_count(); ++f) unit[f] = normalized(newell_normal(tiling, f), {0, 0, 0});
  for (std::size_t v = 0; v < tiling.positions.size(); ++v)
    for (std::size_t a = 0; a < c.faces_of[v].size() && !fixed[v]; ++a)
      for (std::size_t b = a + 1; b < c.faces_of[v].size(); ++b)
        if (dot(unit[c.faces_of[v][a]], unit[c.faces_of[v][b]]) < crease_cosine) {
          fixed[v] = true;
          break;
        }
  auto sound = [&](Index v) {
    for (Index f : c.faces_of[v])
      if (!(worst_corner_sine(tiling, std::size_t(f)) > kTargetSine)) return false;
    return true;
  };
  // Between projections a vertex moves in its tangent plane (the normal of its
  // last closest point): a closest-point query per vertex costs more than the
  // rest of a sweep.
  constexpr int kSweepsPerProjection = 3;
  std::vector<Vector3> normal(tiling.positions.size(), Vector3{0, 0, 0});
  std::vector<char> off_surface(tiling.positions.size(), 0);  // moved in a tangent plane since its last projection
  for (std::size_t v = 0; v < tiling.positions.size(); ++v)
    if (!fixed[v]) normal[v] = surface(tiling.positions[v]).normal;
  std::size_t moves = 0;
  for (int sweep = 0; sweep < iterations; ++sweep) {
    const bool project = (sweep + 1) % kSweepsPerProjection == 0 || sweep + 1 == iterations;
    for (std::size_t v = 0; v < tiling.positions.size(); ++v) {
      if (fixed[v] || c.neighbours[v].empty()) continue;
      Point3 centre{0, 0, 0};
      for (Index u : c.neighbours[v]) centre = add(centre, tiling.positions[u]);
      const Point3 start = tiling.positions[v];
      Vector3 step = sub(scale(centre, 1.0 / double(c.neighbours[v].size())), start);
      step = sub(step, scale(normal[v], dot(step, normal[v])));
      Point3 target = add(start, step);
      Vector3 target_normal = normal[v];
      if (project) {
        const ClosestPoints::Hit hit = surface(target);
        target = hit.point;
        target_normal = hit.normal;
      }
      tiling.positions[v] = target;
      if (sound(Index(v))) {
        normal[v] = target_normal;
        off_surface[v] = !project;
        ++moves;
      } else {
        tiling.positions[v] = start;
      }
    }
  }
  // A vertex whose last accepted move was in a tangent plane goes back onto
  // the surface (if that keeps its faces sound; it is off by a sliver else).
  for (std::size_t v = 0; v < tiling.positions.size(); ++v)
    if (off_surface[v]) {
      const Point3 start = tiling.positions[v];
      tiling.positions[v] = surface(start).point;
      if (!sound(Index(v))) tiling.positions[v] = start;
    }
  return moves;
}

std::size_t fit_to_surface(PolygonMesh& tiling, const ClosestPoints& surface, int sweeps) {
  const Connectivity c = connectivity(tiling);
  const std::size_t vertices = tiling.positions.size();
  const std::vector<Point3> start = tiling.positions;
  std::vector<Vector3> face_offset(tiling.face_count());
  for (int sweep = 0; sweep < sweeps; ++sweep) {
    for (std::size_t f = 0; f < tiling.face_count(); ++f) {
      const Index* v = tiling.face(f);
      const std::size_t n = tiling.degree(f);
      Point3 centre{0, 0, 0};
      for (std::size_t i = 0; i < n; ++i) centre = add(centre, tiling.positions[v[i]]);
      centre = scale(centre, 1.0 / double(n));
      face_offset[f] = sub(surface(centre).point, centre);
    }
    const std::vector<Point3> before = tiling.positions;
    for (std::size_t v = 0; v < vertices; ++v) {
      if (c.fixed[v] || c.faces_of[v].empty()) continue;  // the boundary stays
      Vector3 mean{0, 0, 0};
      for (Index f : c.faces_of[v]) mean = add(mean, face_offset[f]);
      mean = scale(mean, 1.0 / double(c.faces_of[v].size()));
      const Vector3 own = sub(surface(before[v]).point, before[v]);
      tiling.positions[v] = add(before[v], scale(add(own, mean), 0.5));
    }
    // Undo the moves around faces that stopped being sound.
    std::vector<char> undo(vertices, 0);
    for (std::size_t f = 0; f < tiling.face_count(); ++f)
      if (!(worst_corner_sine(tiling, f) > kTargetSine))
        for (std::size_t i = 0; i < tiling.degree(f); ++i) undo[tiling.face(f)[i]] = 1;
    for (std::size_t v = 0; v < vertices; ++v)
      if (undo[v]) tiling.positions[v] = before[v];
  }
  std::size_t moved = 0;
  for (std::size_t v = 0; v < vertices; ++v) moved += tiling.positions[v] != start[v];
  return moved;
}

}  // namespace varimesh::quadrangulate
