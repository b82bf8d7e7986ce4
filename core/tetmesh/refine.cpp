// Sections 2.5.2.3 to 2.5.2.7: initial vertices and batched Delaunay refinement.
#include <algorithm>
#include <cmath>
#include <set>
#include <span>
#include <unordered_set>

#include "mesh/vector_math.h"
#include "tetmesh/triangulation.h"

namespace varimesh::tetmesh {
namespace {

VertexHandle insert_vertex(Delaunay& dt, const Point3& p, Site site, Index feature, CellHandle hint = CellHandle()) {
  const std::size_t before = dt.number_of_vertices();
  VertexHandle v = dt.insert(to_cgal(p), hint);
  if (dt.number_of_vertices() == before) return VertexHandle();  // already a vertex
  v->info().site = site;
  v->info().feature = feature;
  v->info().serial = Index(before);  // vertices are never removed: the count is a unique serial
  return v;
}

// Points along a polyline at the given fractions of its length.
std::vector<Point3> along(const std::vector<Point3>& polyline, const std::vector<double>& fractions) {
  std::vector<double> length{0};
  for (std::size_t i = 1; i < polyline.size(); ++i) length.push_back(length.back() + norm(sub(polyline[i], polyline[i - 1])));
  std::vector<Point3> out;
  for (double f : fractions) {
    const double target = f * length.back();
    std::size_t i = std::size_t(std::lower_bound(length.begin(), length.end(), target) - length.begin());
    i = std::clamp<std::size_t>(i, 1, polyline.size() - 1);
    const double span = length[i] - length[i - 1], t = span > 0 ? (target - length[i - 1]) / span : 0;
    out.push_back(add(scale(polyline[i - 1], 1 - t), scale(polyline[i], t)));
  }
  return out;
}

double circumradius(const Point3& a, const Point3& b, const Point3& c) {
  const double ab = norm(sub(b, a)), bc = norm(sub(c, b)), ca = norm(sub(a, c));
  const double twice_area = norm(cross(sub(b, a), sub(c, a)));
  return twice_area > 0 ? ab * bc * ca / (2 * twice_area) : std::numeric_limits<double>::infinity();
}

// Which patches and creases a vertex lies on, for the topology criterion.
class Membership {
 public:
  explicit Membership(const Domain& domain) : features_(domain.features()) {
    const TriangleMesh& mesh = domain.surface();
    vertex_patches_.resize(mesh.positions.size());
    for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
      for (Index v : mesh.triangles[f])
        if (features_.vertex_kind[v] != VertexKind::smooth) insert_sorted(vertex_patches_[v], features_.face_patch[f]);
    crease_patches_.resize(features_.creases.size());
    for (std::size_t c = 0; c < features_.creases.size(); ++c)
      for (Index v : features_.creases[c].vertices)
        for (Index p : vertex_patches_[v]) insert_sorted(crease_patches_[c], p);
    vertex_creases_.resize(mesh.positions.size());
    for (std::size_t c = 0; c < features_.creases.size(); ++c)
      for (Index v : features_.creases[c].vertices) insert_sorted(vertex_creases_[v], Index(c));
  }
  // Interior and box vertices count as on every patch: a boundary facet
  // reaching one is bad anyway (refine_batch).
  bool on_patch(const VertexInfo& v, Index patch) const {
    switch (v.site) {
      case Site::surface: return v.feature == patch;
      case Site::crease: return contains(crease_patches_[v.feature], patch);
      case Site::feature: return contains(vertex_patches_[v.feature], patch);
      default: return true;
    }
  }
  bool on_crease(const VertexInfo& v, Index crease) const {
    if (v.site == Site::crease) return v.feature == crease;
    if (v.site == Site::feature) return contains(vertex_creases_[v.feature], crease);
    return false;
  }

 private:
  static void insert_sorted(std::vector<Index>& list, Index x) {
    auto it = std::lower_bound(list.begin(), list.end(), x);
    if (it == list.end() || *it != x) list.insert(it, x);
  }
  static bool contains(const std::vector<Index>& list, Index x) { return std::binary_search(list.begin(), list.end(), x); }
  const Features& features_;
  std::vector<std::vector<Index>> vertex_patches_, crease_patches_, vertex_creases_;
};

constexpr double kCreaseProtection = 0.2;       // in multiples of the size criterion
// Acute creases, those with a dihedral angle under kAcuteCreaseDegrees
// somewhere, get a tube of kCreaseTubeFraction × the size around them that
// only crease vertices may enter (see acute_crease_tubes below); crease points
// snapped into it keep kTubeSpacing × its radius apart.
constexpr double kAcuteCreaseDegrees = 56;
constexpr double kCreaseTubeFraction = 0.7;
constexpr double kTubeSpacing = 0.5;
constexpr double kTopologyErrorFraction = 0.1;  // of ε, see the facet criteria

// The size criterion at p: the sizing field's, else the constant size.
double size_at(const Point3& p, const ResolvedCriteria& criteria) {
  return criteria.sizing ? (*criteria.sizing)(p) : criteria.size;
}

struct Candidate {
  Point3 point;
  Site site = Site::interior;
  Index feature = -1;
  double badness = 0;  // how far past its worst criterion (1 = at the bound)
  bool between_creases = false;  // a tetrahedron's circumcentre, all its vertices on creases
  // A cell near the point, where point location starts. A walk from an
  // arbitrary cell crosses O(n^(1/3)) cells: without hints, refinement cost
  // fandisk 0.41 ms a vertex at 140,000 vertices against 0.21 at 19,560.
  // Null: no hint.
  CellHandle hint{};
};

struct CellHash {
  std::size_t operator()(CellHandle c) const { return std::hash<const void*>()(&*c); }
};

// Selects and inserts Steiner points whose conflict regions do not overlap.
// (The reference also reserves the cells around each region; on a coarse
// first mesh that left a handful of points per batch and refinement stalled.)
class IndependentSet {
 public:
  IndependentSet(Delaunay& dt, const RestrictedDelaunay& restricted, const Domain& domain, const ResolvedCriteria& criteria)
      : dt_(dt), restricted_(restricted), domain_(domain), criteria_(criteria) {}

  // Replaces a point that encroaches a restricted facet's (edge's) surface
  // Delaunay ball by that facet's (edge's) Steiner point, then tries to claim
  // its conflict region. Returns whether it was claimed.
  bool try_claim(Candidate candidate) {
    if (!protect_creases(candidate)) return false;
    if (!conflicts(candidate.point, candidate.hint)) return false;
    for (int depth = 0; depth < 3; ++depth) {
      std::optional<Candidate> encroached = encroached_primitive(candidate);
      if (!encroached) break;
      candidate = *encroached;
      candidate.hint = conflict_.front();
      // A facet's surface point stands in for the candidate: it must keep
      // out of an acute crease's tube too.
      if (candidate.site == Site::surface && domain_.has_crease_tubes() && !keep_out_of_tube(candidate)) return false;
      if (!conflicts(candidate.point, candidate.hint)) return false;
    }
    for (CellHandle c : conflict_)
      if (taken_.count(c)) return false;
    for (CellHandle c : conflict_) taken_.insert(c);
    chosen_.push_back({candidate, conflict_.front()});
    return true;
  }

  std::size_t insert_all() {
    std::size_t inserted = 0;
    // The regions are disjoint, so each hint cell survives the earlier insertions.
    for (const auto& [c, hint] : chosen_) {
      VertexHandle v = insert_vertex(dt_, c.point, c.site, c.feature, hint);
      if (v == VertexHandle()) continue;
      ++inserted;
      std::vector<VertexHandle> neighbours;
      dt_.finite_adjacent_vertices(v, std::back_inserter(neighbours));
      for (VertexHandle w : neighbours) w->info().locked = false;
    }
    return inserted;
  }

 private:
  // Fills conflict_ with the cells whose circumsphere contains p; false when
  // p is already a vertex or outside the triangulation.
  bool conflicts(const Point3& p, CellHandle hint) {
    conflict_.clear();
    Delaunay::Locate_type type;
    int li, lj;
    CellHandle c = hint != CellHandle() ? dt_.locate(to_cgal(p), type, li, lj, hint) : dt_.locate(to_cgal(p), type, li, lj);
    if (type == Delaunay::VERTEX || type == Delaunay::OUTSIDE_CONVEX_HULL || type == Delaunay::OUTSIDE_AFFINE_HULL ||
        dt_.is_infinite(c))
      return false;
    dt_.find_conflicts(to_cgal(p), c, CGAL::Emptyset_iterator(), std::back_inserter(conflict_));
    return !conflict_.empty();
  }

  // The encroached facet (edge) whose ball centre is nearest the candidate:
  // facets first for interior points. The nearest, not the first CGAL lists,
  // so that runs repeat.
  std::optional<Candidate> encroached_primitive(const Candidate& candidate) const {
    if (candidate.site == Site::crease) return std::nullopt;
    std::optional<Candidate> best;
    double best_distance = std::numeric_limits<double>::infinity();
    auto consider = [&](const Point3& center, double radius, Site site, Index feature) {
      const double d = norm(sub(candidate.point, center));
      if (d < radius && (d < best_distance || (d == best_distance && center < best->point))) {
        best_distance = d;
        best = Candidate{center, site, feature, 0};
      }
    };
    if (candidate.site == Site::interior)
      for (CellHandle c : conflict_)
        for (int i = 0; i < 4; ++i) {
          if (!(c->info().restricted_facets & (1u << i))) continue;
          // The ball's radius from the facet's first vertex by serial: a
          // cell's vertex order depends on memory layout, and the radius
          // from another vertex differs in the last bits.
          const FacetKey key = facet_key({c, i});
          auto it = restricted_.facets.find(key);
          if (it == restricted_.facets.end()) continue;
          const Point3& center = it->second.surface_point;
          consider(center, norm(sub(to_point(key[0]->point()), center)), Site::surface, it->second.patch);
        }
    if (best) return best;
    for (CellHandle c : conflict_)
      for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j) {
          const EdgeKey key = edge_key(c->vertex(i), c->vertex(j));
          auto it = restricted_.edges.find(key);
          if (it == restricted_.edges.end()) continue;
          const Point3& center = it->second.crease_point;
          consider(center, norm(sub(to_point(key[0]->point()), center)), Site::crease, it->second.crease);
        }
    return best;
  }

  // A point inside an acute crease's tube becomes the crease point nearest
  // it when no vertex lies within kTubeSpacing × the radius of that point;
  // otherwise it is dropped (false).
  bool snap_into_tube(Candidate& candidate, const Domain::CreaseHit& hit, double tube) const {
    if (norm(sub(to_point(dt_.nearest_vertex(to_cgal(hit.point))->point()), hit.point)) < kTubeSpacing * tube) return false;
    candidate = {hit.point, Site::crease, hit.crease, candidate.badness};
    return true;
  }
  // The same for a point that replaced an encroaching one.
  bool keep_out_of_tube(Candidate& candidate) {
    const Domain::CreaseHit hit = domain_.closest_crease(candidate.point);
    const double tube = domain_.crease_tube(hit.crease);
    if (!(tube > 0) || norm(sub(hit.point, candidate.point)) >= tube) return true;
    const CellHandle hint = candidate.hint;
    if (!snap_into_tube(candidate, hit, tube)) return false;
    candidate.hint = hint;
    return true;
  }

  // A point closer to a crease than the protection distance (0.2 × the size
  // there) becomes the crease point nearest it when no vertex lies within
  // half that distance of the crease point. Otherwise a surface point (or
  // the circumcentre of a tetrahedron whose vertices are all on creases)
  // stays where it is if no vertex lies within half that distance of it, and
  // another interior point is dropped. Without the snap, facets across a crease pull
  // surface points ever closer to it (the reference needs creases of at least
  // 90 degrees for its guarantee); with the spacing, vertices near a crease
  // keep apart, so refinement ends.
  bool protect_creases(Candidate& candidate) const {
    if (candidate.site != Site::surface && candidate.site != Site::interior) return true;
    Domain::CreaseHit hit = domain_.closest_crease(candidate.point);
    if (hit.crease < 0) return true;
    const double distance = norm(sub(hit.point, candidate.point));
    if (const double tube = domain_.crease_tube(hit.crease); tube > 0 && distance < tube) return snap_into_tube(candidate, hit, tube);
    if (distance >= kCreaseProtection * criteria_.size) return true;
    const double protection = kCreaseProtection * size_at(hit.point, criteria_);
    if (distance >= protection) return true;
    auto free = [&](const Point3& p) { return norm(sub(to_point(dt_.nearest_vertex(to_cgal(p))->point()), p)) >= 0.5 * protection; };
    if (free(hit.point)) {
      candidate = {hit.point, Site::crease, hit.crease, candidate.badness};
      return true;
    }
    // Other interior points near a crease only crowd it: they wait for the
    // surface and crease points around them. A tetrahedron spanning creases
    // alone has no such points coming, and the perturbation cannot move its
    // vertices off their creases: couplingdown kept 201 slivers without this.
    return (candidate.site == Site::surface || candidate.between_creases) && free(candidate.point);
  }

  Delaunay& dt_;
  const RestrictedDelaunay& restricted_;
  const Domain& domain_;
  const ResolvedCriteria& criteria_;
  std::vector<CellHandle> conflict_;
  std::unordered_set<CellHandle, CellHash> taken_;
  std::vector<std::pair<Candidate, CellHandle>> chosen_;
};

// Whether edges (pairs of vertex ids) form exactly one closed cycle. Fans
// have a handful of edges: flat scans, no maps (this ran for every surface
// vertex in every batch).
bool is_one_cycle(const std::vector<std::array<Index, 2>>& edges) {
  if (edges.empty()) return false;
  // Every vertex on exactly two edge ends (there are an even number of ends).
  thread_local std::vector<Index> ends;
  ends.clear();
  for (const auto& [a, b] : edges) ends.push_back(a), ends.push_back(b);
  std::sort(ends.begin(), ends.end());
  std::size_t vertices = 0;
  for (std::size_t i = 0; i < ends.size(); i += 2, ++vertices)
    if (ends[i] != ends[i + 1] || (i + 2 < ends.size() && ends[i + 2] == ends[i])) return false;
  // The two neighbours of v, in edge order.
  auto around = [&](Index v) {
    std::array<Index, 2> n{-1, -1};
    int k = 0;
    for (const auto& [a, b] : edges) {
      if (a == v) n[k++] = b;
      else if (b == v) n[k++] = a;
      if (k == 2) break;
    }
    return n;
  };
  // Walk from the lowest vertex; the cycle must visit every vertex.
  const Index start = ends.front();
  Index previous = start, current = around(start)[0];
  std::size_t length = 1;
  while (current != start) {
    const std::array<Index, 2> n = around(current);
    const Index step = n[0] != previous ? n[0] : n[1];
    previous = current;
    current = step;
    if (++length > vertices) return false;
  }
  return length == vertices;
}

// The largest edge length over the size at the edge's midpoint.
double longest_edge_ratio(std::span<const Point3> corners, const ResolvedCriteria& criteria) {
  double ratio = 0;
  for (std::size_t i = 0; i < corners.size(); ++i)
    for (std::size_t j = i + 1; j < corners.size(); ++j) ratio = std::max(ratio, edge_size_ratio(corners[i], corners[j], criteria));
  return ratio;
}

// Section 2.5.2.5, size, over 1 when too big: the longest edge over the size
// at its midpoint, or (size by radius) the surface Delaunay ball's radius
// over that of the equilateral triangle of edge the size at its centre.
double facet_size_ratio(std::span<const Point3> corners, const Point3& surface_point, const ResolvedCriteria& criteria) {
  if (!criteria.size_by_radius) return longest_edge_ratio(corners, criteria);
  return norm(sub(surface_point, corners[0])) * std::sqrt(3.0) / size_at(surface_point, criteria);
}

// The same for a tetrahedron: the circumradius over the regular one's.
double cell_size_ratio(std::span<const Point3> corners, const Point3& circumcenter, double circumradius,
                       const ResolvedCriteria& criteria) {
  if (!criteria.size_by_radius) return longest_edge_ratio(corners, criteria);
  return circumradius * 4 / (std::sqrt(6.0) * size_at(circumcenter, criteria));
}

double shortest_edge(std::span<const Point3> corners) {
  double shortest = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < corners.size(); ++i)
    for (std::size_t j = i + 1; j < corners.size(); ++j) shortest = std::min(shortest, norm(sub(corners[i], corners[j])));
  return shortest;
}

// Section 2.5.2.5, topological disk condition: the restricted facets around a
// vertex on a patch (around every boundary vertex, for a manifold boundary)
// form one disk: their edges opposite the vertex close one cycle. A vertex
// that fails it gets the Steiner point of its incident facet farthest from
// the surface, among facets whose surface Delaunay ball is at least
// `min_radius` wide: a tiny facet's point would land on a vertex, again and
// again. Returns how many vertices failed.
std::size_t add_disk_condition_candidates(const RestrictedDelaunay& restricted, bool manifold, double min_radius,
                                          std::vector<Candidate>& out, std::vector<VertexHandle>* failing = nullptr) {
  // Each facet at each of its checked vertices, grouped by vertex serial (a
  // stable sort keeps the facets' order within a fan: ties for the worst go
  // to the first).
  struct Spoke {
    Index vertex;                 // serial
    std::array<Index, 2> link;    // the facet's other two vertices, by serial
    const RestrictedFacet* facet;
    bool wide;
    VertexHandle handle;
  };
  std::vector<Spoke> spokes;
  for (const auto& [key, facet] : restricted.facets)
    for (int i = 0; i < 3; ++i) {
      const VertexInfo& info = key[i]->info();
      if (info.site != Site::surface && !(manifold && (info.site == Site::crease || info.site == Site::feature))) continue;
      const bool wide = norm(sub(facet.surface_point, to_point(key[0]->point()))) >= min_radius;
      spokes.push_back({info.serial, {key[(i + 1) % 3]->info().serial, key[(i + 2) % 3]->info().serial}, &facet, wide, key[i]});
    }
  std::stable_sort(spokes.begin(), spokes.end(), [](const Spoke& a, const Spoke& b) { return a.vertex < b.vertex; });
  std::size_t failed = 0;
  std::vector<std::array<Index, 2>> link;
  for (std::size_t first = 0, last = 0; first < spokes.size(); first = last) {
    link.clear();
    const RestrictedFacet* worst = nullptr;
    for (last = first; last < spokes.size() && spokes[last].vertex == spokes[first].vertex; ++last) {
      link.push_back(spokes[last].link);
      if (spokes[last].wide && (!worst || spokes[last].facet->error > worst->error)) worst = spokes[last].facet;
    }
    if (is_one_cycle(link)) continue;
    ++failed;
    if (failing) failing->push_back(spokes[first].handle);
    if (worst) out.push_back({worst->surface_point, Site::surface, worst->patch, 2.0});
  }
  return failed;
}

// The 1-disk condition on creases: a crease vertex has exactly two restricted
// crease edges. One that does not gets the Steiner point of its incident
// edge farthest from the crease (among those at least `min_radius` long).
std::size_t add_crease_disk_candidates(const RestrictedDelaunay& restricted, double min_radius, std::vector<Candidate>& out,
                                       std::vector<VertexHandle>* failing = nullptr) {
  struct Star {
    int edges = 0;
    const RestrictedEdge* worst = nullptr;
    VertexHandle vertex;
  };
  std::map<Index, Star> stars;
  for (const auto& [key, edge] : restricted.edges)
    for (const VertexHandle& v : key) {
      if (v->info().site != Site::crease) continue;
      Star& star = stars[v->info().serial];
      star.vertex = v;
      ++star.edges;
      const bool wide = norm(sub(edge.crease_point, to_point(key[0]->point()))) >= min_radius;
      if (wide && (!star.worst || edge.error > star.worst->error)) star.worst = &edge;
    }
  std::size_t failed = 0;
  for (const auto& [vertex, star] : stars) {
    if (star.edges == 2) continue;
    ++failed;
    if (failing) failing->push_back(star.vertex);
    if (star.worst) out.push_back({star.worst->crease_point, Site::crease, star.worst->crease, 2.0});
  }
  return failed;
}

// Interior vertices on a body-centred cubic lattice (departure from 2.5.2.3,
// which starts from the boundary samples alone). Refining the interior from
// scratch inserts circumcentres, each leaving cells at half to two thirds of
// the size bound around it, and NODT then evens out the spacing but keeps
// the count. The BCC lattice is the thinnest lattice covering of space (the
// fewest points per volume for a covering radius), and its Delaunay
// tetrahedra (all congruent, dihedral angles 60 and 90 degrees) meet the
// shape criteria; with its spacing just inside
// the size bound, refinement only has the layer along the surface left to
// fill. Measured on the bench models (radius criteria): the sphere 1,516 ->
// 1,363 vertices, the cube 2,199 -> 2,092, in less time.
constexpr double kLatticeSpacing = 0.95;    // of the spacing whose tetrahedra meet the size bound exactly
constexpr double kLatticeClearance = 0.5;   // of the spacing: no lattice point nearer the surface
constexpr double kLatticeWalkPerPoint = 64;  // no lattice when the box holds more than this many times the points the volume does
void insert_interior_lattice(Delaunay& dt, const Domain& domain, const ResolvedCriteria& criteria, const Point3& lo,
                             const Point3& hi) {
  // BCC tetrahedra of cube edge a: edges a and a sqrt(3) / 2, circumradius
  // a sqrt(5) / 4. The a at which they meet the bound: circumradius
  // size sqrt(6) / 4 (radius criteria), or longest edge size.
  const double bound = criteria.size_by_radius ? criteria.size * std::sqrt(6.0) / std::sqrt(5.0) : criteria.size;
  const double a = kLatticeSpacing * bound, clearance_needed = kLatticeClearance * a;
  // The walk covers the bounding box: for a thin part lying across it (a
  // rod along the diagonal, a thin plate) that is thousands of inside tests
  // per lattice point the volume holds.
  std::array<double, 3> half_extent{};
  double walk = 2;  // lattice points in the box
  for (int k = 0; k < 3; ++k) {
    half_extent[k] = std::ceil(0.5 * (hi[k] - lo[k]) / a);
    walk *= 2 * half_extent[k] + 1;
  }
  const double held = 2 * std::abs(signed_enclosed_volume(domain.surface())) / (a * a * a);
  if (!(walk <= kLatticeWalkPerPoint * std::max(held, 1.0))) return;
  const Point3 centre = scale(add(lo, hi), 0.5);
  std::array<long, 3> half{};
  for (int k = 0; k < 3; ++k) half[k] = long(half_extent[k]);
  CellHandle hint;  // the last point's cell: the lattice is walked in order, so point location stays short
  for (long i = -half[0]; i <= half[0]; ++i)
    for (long j = -half[1]; j <= half[1]; ++j)
      for (long k = -half[2]; k <= half[2]; ++k)
        for (const double offset : {0.0, 0.5}) {
          const Point3 p{centre[0] + (double(i) + offset) * a, centre[1] + (double(j) + offset) * a,
                         centre[2] + (double(k) + offset) * a};
          double clearance = 0;
          if (!domain.inside(p, &clearance)) continue;
          if (clearance < clearance_needed && norm(sub(domain.closest_on_surface(p).point, p)) < clearance_needed) continue;
          if (const VertexHandle v = insert_vertex(dt, p, Site::interior, -1, hint); v != VertexHandle()) hint = v->cell();
        }
}

}  // namespace

// A wedge sharper than about 57 degrees stalled the refinement: a surface
// point near the crease is nearer the other patch's points than the crease
// vertices are, so facets joined the two patches across the wedge and every
// Steiner point meant to mend them landed next to a vertex already there.
// CGAL protects creases with weighted balls; this Delaunay triangulation
// keeps a tube around an acute crease free of all but crease vertices
// instead (Steiner points inside snap to the crease or are dropped, patch
// samples and optimisation moves stay out), with the crease sampled at the
// tube's radius. Of 272 triangular prisms (docs/tetmesh.md), 33 that were
// refused now mesh with their boundary on the input, and 11 that meshed
// (10 of them with bad elements left and their boundary off the input) are
// refused (tetmesh.cpp); most wedges of 45° and under still stall. Creases
// of 56° and more get no tube: the shared models' vertex counts are as before.
std::vector<double> acute_crease_tubes(const Domain& domain, const ResolvedCriteria& criteria) {
  const Features& features = domain.features();
  std::vector<double> tubes(features.creases.size(), 0.0);
  for (std::size_t c = 0; c < features.creases.size(); ++c) {
    if (!(features.crease_angle[c] < kAcuteCreaseDegrees)) continue;
    double size = std::numeric_limits<double>::infinity();
    for (Index v : features.creases[c].vertices) size = std::min(size, size_at(domain.surface().positions[v], criteria));
    tubes[c] = kCreaseTubeFraction * size;
  }
  return tubes;
}

double edge_size_ratio(const Point3& a, const Point3& b, const ResolvedCriteria& criteria) {
  const double length = norm(sub(a, b));
  // No point's size is below the field's smallest: shorter edges are fine anyway.
  const bool local = criteria.sizing && length > criteria.sizing->smallest();
  return length / (local ? (*criteria.sizing)(scale(add(a, b), 0.5)) : criteria.size);
}

void insert_initial_vertices(Delaunay& dt, const Domain& domain, const ResolvedCriteria& criteria) {
  const TriangleMesh& mesh = domain.surface();
  const Features& features = domain.features();
  Point3 lo = mesh.positions[0], hi = lo;
  for (const auto& p : mesh.positions)
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], p[k]), hi[k] = std::max(hi[k], p[k]);
  const double margin = norm(sub(hi, lo));
  for (int corner = 0; corner < 8; ++corner) {
    Point3 p;
    for (int k = 0; k < 3; ++k) p[k] = (corner >> k & 1) ? hi[k] + margin : lo[k] - margin;
    insert_vertex(dt, p, Site::box, -1);
  }
  for (Index v : features.feature_vertices) insert_vertex(dt, mesh.positions[v], Site::feature, v);
  // Creases: one sample per size, and at least one inside an open crease
  // (two where it ends where it began, three on a cycle), so that no two
  // crease edges join the same two vertices. (Two on every open crease left
  // short creases between corners sampled at a third of their length:
  // fandisk, radius criteria at 25°, seeds 1 to 4, 1,155 -> 1,088 vertices
  // with one; the elephant 2,680 -> 2,648, anchor 1,606 -> 1,568.)
  for (std::size_t c = 0; c < features.creases.size(); ++c) {
    const Crease& crease = features.creases[c];
    const int fewest = crease.cyclic ? 3 : crease.vertices.front() == crease.vertices.back() ? 2 : 1;
    std::vector<Point3> polyline;
    for (Index v : crease.vertices) polyline.push_back(mesh.positions[v]);
    if (crease.cyclic) polyline.push_back(polyline.front());
    double length = 0;
    for (std::size_t i = 1; i < polyline.size(); ++i) length += norm(sub(polyline[i], polyline[i - 1]));
    const double tube = domain.crease_tube(Index(c));
    // Not below half the size: a small feature size in a sizing field
    // would otherwise sample the whole crease at its smallest.
    const double spacing = tube > 0 ? std::min(criteria.size, std::max(tube, 0.5 * criteria.size)) : criteria.size;
    const int samples = std::max(fewest, int(std::ceil(length / spacing)) - 1);
    std::vector<double> fractions;
    for (int i = 0; i < samples; ++i) fractions.push_back((i + (crease.cyclic ? 0.0 : 1.0)) / (samples + (crease.cyclic ? 0.0 : 1.0)));
    for (const Point3& p : along(polyline, fractions)) insert_vertex(dt, p, Site::crease, Index(c));
  }
  // Patches: area-uniform samples, about one per size² of area and at least
  // three, none within half a size of another vertex. Fewer let the dual
  // Voronoi edges of the first mesh miss a thin patch entirely (a torus's tube).
  // Beyond the first three, none within half a size of a crease either: the
  // crease vertices are up to a size apart, so a sample nearer than that can
  // be the nearest vertex of a crease point between two of them, and the
  // restricted crease edges through it fail the topology test, which inserts
  // a crease point there (cube.off, radius criteria: 2,086 -> 2,072
  // vertices at seed 1, 9 fewer over seeds 1 to 8; scratch driver). Not
  // beside acute creases, whose tubes keep samples out already and whose
  // wedges need the samples near their other creases (11 fewer prisms of
  // the wedge sweep meshed).
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> unit(0, 1);
  std::vector<std::vector<Index>> patch_faces(features.patch_count);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) patch_faces[features.face_patch[f]].push_back(Index(f));
  for (std::size_t patch = 0; patch < patch_faces.size(); ++patch) {
    std::vector<double> cumulative;
    double area = 0;
    for (Index f : patch_faces[patch]) {
      const auto& t = mesh.triangles[f];
      area += 0.5 * norm(cross(sub(mesh.positions[t[1]], mesh.positions[t[0]]), sub(mesh.positions[t[2]], mesh.positions[t[0]])));
      cumulative.push_back(area);
    }
    const auto samples = std::size_t(std::clamp(area / (criteria.size * criteria.size), 3.0, 100000.0));
    auto sample = [&] {
      const std::size_t k = std::min(cumulative.size() - 1, std::size_t(std::lower_bound(cumulative.begin(), cumulative.end(), unit(rng) * area) - cumulative.begin()));
      const auto& t = mesh.triangles[patch_faces[patch][k]];
      const double r1 = std::sqrt(unit(rng)), r2 = unit(rng);
      return add(add(scale(mesh.positions[t[0]], 1 - r1), scale(mesh.positions[t[1]], r1 * (1 - r2))), scale(mesh.positions[t[2]], r1 * r2));
    };
    auto near_a_crease = [&](const Point3& p) {
      const Domain::CreaseHit hit = domain.closest_crease(p);
      return hit.crease >= 0 && norm(sub(hit.point, p)) < 0.5 * criteria.size;
    };
    for (std::size_t s = 0; s < samples; ++s) {
      Point3 p = sample();
      // The first three keep their place outside the tubes (a few tries):
      // a thin patch beside an acute crease still gets its samples.
      for (int retry = 0; s < 3 && retry < 20 && domain.in_crease_tube(p); ++retry) p = sample();
      if (s >= 3 && norm(sub(to_point(dt.nearest_vertex(to_cgal(p))->point()), p)) < 0.5 * criteria.size) continue;
      if (s >= 3 && !domain.has_crease_tubes() && near_a_crease(p)) continue;
      if (domain.in_crease_tube(p)) continue;
      insert_vertex(dt, p, Site::surface, Index(patch));
    }
  }
  // Not with a sizing field (the lattice has one spacing), nor beside acute
  // creases: there the recovery of the wedge depends on the samples around
  // its tube, and with the lattice 10 fewer of the 272 prisms of the wedge
  // sweep (docs/tetmesh.md) meshed, the 50-degree one among them, even with
  // lattice points kept three spacings beyond the tubes.
  if (!criteria.sizing && !domain.has_crease_tubes()) insert_interior_lattice(dt, domain, criteria, lo, hi);
}

namespace {

// The elements failing a criterion (2.5.2.5), each with its Steiner point
// (2.5.2.6): crease edges and facets worst first, the tetrahedra in serial
// order; with their counts, and the smallest dihedral angle over the
// restricted tetrahedra.
struct BadElements {
  std::vector<Candidate> edges, facets, tetrahedra;
  // The vertices of each bad edge, facet and tetrahedron, and each vertex
  // failing a disk condition (also those with no candidate).
  std::vector<std::vector<VertexHandle>> elements;
  BatchResult counts;
};

// Topology and the disk condition insert crease points only this far from
// the edge's ends. Where two creases run closer than a few times this (a
// step on couplingdown 0.025 high, a quarter of the size), edges between
// them kept failing the topology test and each insertion halved the
// spacing: crease points 0.0007 apart, and with seeds 2 and 3 127 and 160
// slivers down to 0.02 degrees (2 to 4 left with the spacing).
// The disk condition on patch fans keeps its candidates as far from the
// facets' vertices (below).
double smallest_crease_spacing(const ResolvedCriteria& criteria) {
  const double smallest_size = criteria.sizing ? criteria.sizing->smallest() : criteria.size;
  return 0.5 * kCreaseProtection * smallest_size;
}

BadElements find_bad_elements(Delaunay& dt, const Domain& domain, const RestrictedDelaunay& restricted,
                              const ResolvedCriteria& criteria) {
  Membership membership(domain);
  BadElements bad;
  BatchResult& result = bad.counts;

  // Crease edges, worst first.
  std::vector<Candidate>& edges = bad.edges;
  const double min_crease_spacing = smallest_crease_spacing(criteria);
  for (const auto& [key, edge] : restricted.edges) {
    const std::array<Point3, 2> ends{to_point(key[0]->point()), to_point(key[1]->point())};
    double badness = std::max(longest_edge_ratio(ends, criteria), edge.error / criteria.crease_approximation);
    const bool wide = std::min(norm(sub(edge.crease_point, ends[0])), norm(sub(edge.crease_point, ends[1]))) >= min_crease_spacing;
    if (criteria.topology && wide && !(membership.on_crease(key[0]->info(), edge.crease) && membership.on_crease(key[1]->info(), edge.crease)))
      badness = std::max(badness, 2.0);
    if (!(badness > 1)) continue;
    edges.push_back({edge.crease_point, Site::crease, edge.crease, badness, false, key[0]->cell()});
    bad.elements.push_back({key[0], key[1]});
  }
  result.bad_edges = edges.size();
  std::vector<VertexHandle> failing;
  result.bad_vertices = add_crease_disk_candidates(restricted, min_crease_spacing, edges, &failing);
  std::sort(edges.begin(), edges.end(), [](const Candidate& a, const Candidate& b) { return a.badness > b.badness; });

  // Facets, worst first.
  std::vector<Candidate>& facets = bad.facets;
  for (const auto& [key, facet] : restricted.facets) {
    const std::array<Point3, 3> corners{to_point(key[0]->point()), to_point(key[1]->point()), to_point(key[2]->point())};
    double badness = std::max(facet_size_ratio(corners, facet.surface_point, criteria), facet.error / criteria.approximation);
    badness = std::max(badness, circumradius(corners[0], corners[1], corners[2]) / shortest_edge(corners) / criteria.facet_radius_edge);
    // Topology: only facets that also stray from the surface. A facet within
    // a tenth of ε of it, across patches that meet at a corner, is as good a
    // boundary piece as any, and refining it only crowds the corner. Across
    // a crease the circumcentre can be near the surface while the facet cuts
    // the crease: its centroid says how far it strays.
    if (criteria.topology) {
      bool on_one_patch = true;
      for (const VertexHandle& v : key) on_one_patch = on_one_patch && membership.on_patch(v->info(), facet.patch);
      if (!on_one_patch) {
        const double allowed = kTopologyErrorFraction * criteria.approximation;
        const Point3 centroid = scale(add(add(corners[0], corners[1]), corners[2]), 1.0 / 3);
        if (facet.error > allowed || norm(sub(domain.closest_on_surface(centroid).point, centroid)) > allowed)
          badness = std::max(badness, 2.0);
      }
    }
    // Every boundary facet has its vertices on the surface (as CGAL's
    // default facet topology): one interior vertex can dent the boundary by
    // far more than ε while the facet's circumcentre stays close.
    for (const VertexHandle& v : key)
      if (v->info().site == Site::interior || v->info().site == Site::box) badness = std::max(badness, 2.0);
    if (!(badness > 1)) continue;
    facets.push_back({facet.surface_point, Site::surface, facet.patch, badness, false, key[0]->cell()});
    bad.elements.push_back({key[0], key[1], key[2]});
  }
  result.bad_facets = facets.size();
  result.bad_vertices += add_disk_condition_candidates(restricted, criteria.manifold, min_crease_spacing, facets, &failing);
  for (VertexHandle v : failing) bad.elements.push_back({v});
  std::sort(facets.begin(), facets.end(), [](const Candidate& a, const Candidate& b) { return a.badness > b.badness; });

  // Tetrahedra. The bad ones are put in serial order (refine_batch's random
  // choices pick by position), not all the inside ones: sorting every cell
  // each batch was O(n log n) a batch.
  std::vector<std::pair<std::array<Index, 4>, Candidate>> bad_cells;
  for (CellHandle c : dt.finite_cell_handles()) {
    if (!c->info().inside) continue;
    std::array<Point3, 4> corners;  // per cell per batch: no allocation
    const std::array<VertexHandle, 4> vertices = vertices_by_serial(c);
    for (int k = 0; k < 4; ++k) corners[k] = to_point(vertices[k]->point());
    const Point3 circumcenter = to_point(c->info().circumcenter);
    const double radius = norm(sub(circumcenter, corners[0]));
    const double badness = std::max(cell_size_ratio(corners, circumcenter, radius, criteria),
                                    radius / shortest_edge(corners) / criteria.cell_radius_edge);
    result.worst_dihedral = std::min(result.worst_dihedral, dihedral_range(c)[0]);
    if (!(badness > 1)) continue;
    bool between_creases = true;
    for (int i = 0; i < 4; ++i)
      between_creases = between_creases && (c->vertex(i)->info().site == Site::crease || c->vertex(i)->info().site == Site::feature);
    bad_cells.push_back({serial_key(c), {to_point(c->info().circumcenter), Site::interior, -1, badness, between_creases, c}});
    bad.elements.push_back({vertices.begin(), vertices.end()});
  }
  std::sort(bad_cells.begin(), bad_cells.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  bad.tetrahedra.reserve(bad_cells.size());
  for (const auto& [key, candidate] : bad_cells) bad.tetrahedra.push_back(candidate);
  result.bad_tetrahedra = bad.tetrahedra.size();
  return bad;
}

}  // namespace

BatchResult refine_batch(Delaunay& dt, const Domain& domain, const RestrictedDelaunay& restricted,
                         const ResolvedCriteria& criteria, std::mt19937_64& rng, bool last_resort) {
  BadElements bad = find_bad_elements(dt, domain, restricted, criteria);
  BatchResult result = bad.counts;
  IndependentSet set(dt, restricted, domain, criteria);
  for (const Candidate& c : bad.edges) set.try_claim(c);
  for (const Candidate& c : bad.facets) set.try_claim(c);
  // Tetrahedra by multiple choice (2.5.2.7).
  std::vector<Candidate>& tets = bad.tetrahedra;
  constexpr int kChoices = 20, kMisses = 50;
  for (int misses = 0; !tets.empty() && misses < kMisses;) {
    std::size_t best = 0;
    for (int k = 0; k < kChoices; ++k) {
      std::size_t i = std::uniform_int_distribution<std::size_t>(0, tets.size() - 1)(rng);
      if (k == 0 || tets[i].badness > tets[best].badness) best = i;
    }
    misses = set.try_claim(tets[best]) ? 0 : misses + 1;
    tets[best] = tets.back();
    tets.pop_back();
  }
  result.inserted = set.insert_all();
  if (last_resort && result.inserted == 0 && result.bad_vertices > 0) {
    // A tenth of the usual spacing (for crease and fan candidates alike):
    // near enough for the thin blade that needed it, not a vertex on top of
    // another.
    const double near_spacing = 0.1 * smallest_crease_spacing(criteria);
    IndependentSet near_ends(dt, restricted, domain, criteria);
    std::vector<Candidate> candidates;
    add_crease_disk_candidates(restricted, near_spacing, candidates);
    add_disk_condition_candidates(restricted, criteria.manifold, near_spacing, candidates);
    for (const Candidate& c : candidates) near_ends.try_claim(c);
    result.inserted = near_ends.insert_all();
  }
  return result;
}

std::vector<Failure> find_failures(Delaunay& dt, const Domain& domain, const RestrictedDelaunay& restricted,
                                   const ResolvedCriteria& criteria) {
  BadElements bad = find_bad_elements(dt, domain, restricted, criteria);
  std::vector<Failure> failures;
  failures.reserve(bad.elements.size());
  for (auto& vertices : bad.elements) {
    Failure f;
    f.vertices = std::move(vertices);
    for (VertexHandle v : f.vertices) f.serials.push_back(v->info().serial);
    std::sort(f.serials.begin(), f.serials.end());
    failures.push_back(std::move(f));
  }
  return failures;
}

}  // namespace varimesh::tetmesh
