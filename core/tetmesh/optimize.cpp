// Sections 2.5.2.8 and 2.5.2.9: Natural-ODT optimisation and sliver perturbation.
#include <algorithm>
#include <bit>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>
#include <queue>

#include "mesh/vector_math.h"
#include "tetmesh/tetmesh.h"
#include "tetmesh/triangulation.h"

namespace varimesh::tetmesh {
namespace {

double volume(CellHandle c) {
  const std::array<VertexHandle, 4> v = vertices_by_serial(c);
  return std::abs(CGAL::volume(v[0]->point(), v[1]->point(), v[2]->point(), v[3]->point()));
}

bool fixed(const VertexInfo& info) { return info.site == Site::feature || info.site == Site::box; }

// A surface or interior vertex at p would enter an acute crease's tube (refine.cpp).
bool off_crease_in_tube(const VertexInfo& info, const Point3& p, const Domain& domain) {
  return (info.site == Site::surface || info.site == Site::interior) && domain.in_crease_tube(p);
}

// The projection of p onto the part of the domain vertex v lives on.
Point3 onto_site(const VertexInfo& info, const Point3& p, const Domain& domain) {
  if (info.site == Site::surface) return domain.closest_on_surface(p).point;
  if (info.site == Site::crease) return domain.closest_on_crease(p, info.feature);
  return p;
}

// Fills `cells` (a buffer kept across calls: no allocation per vertex).
void finite_incident_cells(const Delaunay& dt, VertexHandle v, std::vector<CellHandle>& cells) {
  cells.clear();
  dt.incident_cells(v, std::back_inserter(cells));
  cells.erase(std::remove_if(cells.begin(), cells.end(), [&](CellHandle c) { return dt.is_infinite(c); }), cells.end());
  sort_by_serials(cells);
}

std::vector<CellHandle> finite_incident_cells(const Delaunay& dt, VertexHandle v) {
  std::vector<CellHandle> cells;
  finite_incident_cells(dt, v, cells);
  return cells;
}

// Facets of the restricted tetrahedra's boundary incident to v, each with its
// area-weighted normal pointing into the domain.
struct BoundaryFacet {
  VertexHandle q, r;
  Vector3 inward_area_normal;
};

void boundary_facets_at(const Delaunay& dt, VertexHandle v, const std::vector<CellHandle>& cells, const Domain& domain,
                        std::vector<BoundaryFacet>& out) {
  out.clear();
  for (CellHandle c : cells) {
    if (!c->info().inside) continue;
    const int iv = c->index(v);
    for (int i = 0; i < 4; ++i) {
      if (i == iv) continue;
      CellHandle n = c->neighbor(i);
      if (!dt.is_infinite(n)) classify(n, domain);
      if (!dt.is_infinite(n) && n->info().inside) continue;
      VertexHandle others[2];
      for (int k = 0, j = 0; k < 4; ++k)
        if (k != i && k != iv) others[j++] = c->vertex(k);
      const Point3 p = to_point(v->point()), q = to_point(others[0]->point()), r = to_point(others[1]->point());
      Vector3 normal = scale(cross(sub(q, p), sub(r, p)), 0.5);
      if (dot(normal, sub(to_point(c->vertex(i)->point()), p)) < 0) normal = scale(normal, -1);  // towards the inside cell
      out.push_back({others[0], others[1], normal});
    }
  }
}

std::vector<BoundaryFacet> boundary_facets_at(const Delaunay& dt, VertexHandle v, const std::vector<CellHandle>& cells,
                                              const Domain& domain) {
  std::vector<BoundaryFacet> out;
  boundary_facets_at(dt, v, cells, domain, out);
  return out;
}

double shortest_incident_edge(const Delaunay& dt, VertexHandle v) {
  std::vector<VertexHandle> neighbours;
  dt.finite_adjacent_vertices(v, std::back_inserter(neighbours));
  double shortest = std::numeric_limits<double>::infinity();
  for (VertexHandle w : neighbours) shortest = std::min(shortest, std::sqrt(CGAL::squared_distance(v->point(), w->point())));
  return shortest;
}

// A vertex whose NODT target is nearer than this fraction of its shortest
// edge has converged: it is locked until a neighbour changes. At 0.02 the
// passes kept moving vertices by a few percent of an edge, which no angle or
// criterion needed: at 0.1 the 9 bench models mesh 1% to 26% faster (3
// seeds each, both sizings) with -4% to +2.4% vertices and every angle still
// within [15, 165]; at 0.2 joint kept a tetrahedron at 8.7 degrees.
constexpr double kConverged = 0.1;

// How far from the surface the circumcentre of the farthest of v's boundary
// facets lies, with v at `at`. Only facets whose three vertices are on v's
// patch count: facets across creases answer to the topology criterion.
double patch_facet_error(const VertexInfo& v, const std::vector<BoundaryFacet>& facets, const Point3& at, const Domain& domain) {
  if (v.site != Site::surface) return 0;
  double error = 0;
  for (const BoundaryFacet& f : facets) {
    const VertexInfo &q = f.q->info(), &r = f.r->info();
    if (q.site != Site::surface || r.site != Site::surface || q.feature != v.feature || r.feature != v.feature) continue;
    const std::optional<Point3> center = triangle_circumcenter(at, to_point(f.q->point()), to_point(f.r->point()));
    if (!center) return std::numeric_limits<double>::infinity();  // the move would flatten a facet
    error = std::max(error, norm(sub(domain.closest_on_surface(*center).point, *center)));
  }
  return error;
}

// Optimisation moves of boundary vertices keep their facets within this
// fraction of ε of the surface, or no farther than before. Refinement leaves
// most facets just under ε: moves that pushed them over only sent the
// refinement back to the same places, and every round of passes added
// vertices where the surface curves most (elephant: 7,224 vertices against
// 2,442 of refinement alone). Half, because the circumcentre's closest
// distance underestimates the distance along the dual edge that the
// criterion measures. The perturbation, after the last refinement, keeps
// them within ε itself: at half, it rejected five moves in six and took
// four times as long.
constexpr double kMoveApproximationFraction = 0.5;

// A fingerprint of a surface vertex at `at` with its boundary facets, the
// same whatever order they are listed in: a vertex whose move was refused
// keeps its facets until a neighbour moves, and a pass need not measure
// their error again. Of the errors before a move that the passes needed,
// half matched (fandisk 2,848 of 6,082, elephant 27,483 of 52,236).
std::uint64_t facets_key(const Point3& at, const std::vector<BoundaryFacet>& facets) {
  auto mix = [](std::uint64_t h) {
    h ^= h >> 33, h *= 0xff51afd7ed558ccdULL, h ^= h >> 33, h *= 0xc4ceb9fe1a85ec53ULL, h ^= h >> 33;
    return h;
  };
  auto point_hash = [&](const Point3& p) {
    std::uint64_t h = 0;
    for (double x : p) h = mix(h ^ std::bit_cast<std::uint64_t>(x));
    return h;
  };
  std::uint64_t key = point_hash(at);
  for (const BoundaryFacet& f : facets) {
    const std::uint64_t q = point_hash(to_point(f.q->point())), r = point_hash(to_point(f.r->point()));
    key += mix(std::min(q, r) * 31 + std::max(q, r));  // a sum: any order
  }
  return mix(key) | 1;  // never 0, the key of no measure
}

// patch_facet_error at v's own position, measured once while it and its facets stay.
double patch_facet_error_here(VertexInfo& v, const std::vector<BoundaryFacet>& facets, const Point3& at, const Domain& domain) {
  const std::uint64_t key = facets_key(at, facets);
  if (v.facet_error_key != key) {
    v.facet_error = patch_facet_error(v, facets, at, domain);
    v.facet_error_key = key;
  }
  return v.facet_error;
}

bool keeps_facets_close(double before, double after, double approximation, double fraction = kMoveApproximationFraction) {
  return after <= std::max(before, fraction * approximation);
}

// A boundary vertex projected back onto a crease or the surface can land next
// to a neighbour (near the end of a crease, across a thin step); the tiny
// edge stays as a sliver no perturbation along the crease can break. Moves
// that halve a boundary vertex's shortest edge to under this fraction of its
// mean edge are not made.
constexpr double kCollapseFraction = 0.2;

// Interleaves the bits of three 21-bit integers: cells of vertices close on
// this curve are close in space.
std::uint64_t morton_code(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  auto spread = [](std::uint64_t a) {
    a &= 0x1fffff;
    a = (a | a << 32) & 0x1f00000000ffffULL;
    a = (a | a << 16) & 0x1f0000ff0000ffULL;
    a = (a | a << 8) & 0x100f00f00f00f00fULL;
    a = (a | a << 4) & 0x10c30c30c30c30c3ULL;
    a = (a | a << 2) & 0x1249249249249249ULL;
    return a;
  };
  return spread(x) | spread(y) << 1 | spread(z) << 2;
}

// Orders vertices along a space-filling curve, ties by serial: a pass that
// visits them in that order finds the previous vertex's cells still in cache.
void sort_along_curve(std::vector<VertexHandle>& vertices) {
  if (vertices.empty()) return;
  double lo[3], hi[3];
  for (int d = 0; d < 3; ++d) lo[d] = hi[d] = vertices[0]->point()[d];
  for (VertexHandle v : vertices)
    for (int d = 0; d < 3; ++d) lo[d] = std::min(lo[d], v->point()[d]), hi[d] = std::max(hi[d], v->point()[d]);
  const double extent = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-300});
  const double cells = double((1u << 21) - 1) / extent;
  std::vector<std::pair<std::uint64_t, VertexHandle>> keyed;
  keyed.reserve(vertices.size());
  for (VertexHandle v : vertices) {
    std::uint32_t q[3];
    for (int d = 0; d < 3; ++d) q[d] = std::uint32_t((v->point()[d] - lo[d]) * cells);
    keyed.emplace_back(morton_code(q[0], q[1], q[2]), v);
  }
  std::sort(keyed.begin(), keyed.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first < b.first : a.second->info().serial < b.second->info().serial;
  });
  for (std::size_t i = 0; i < keyed.size(); ++i) vertices[i] = keyed[i].second;
}

bool excellent(CellHandle c, double lo, double hi) {
  auto [min, max] = dihedral_range(c);
  return min >= lo && max <= hi;
}

}  // namespace

namespace {

bool positively_oriented(const Delaunay& dt, CellHandle c) {
  return !dt.is_infinite(c) &&
         CGAL::orientation(c->vertex(0)->point(), c->vertex(1)->point(), c->vertex(2)->point(), c->vertex(3)->point()) == CGAL::POSITIVE;
}

// Whether the cells around vertex v, which has just moved, are still
// positively oriented and locally Delaunay against every neighbour.
bool still_delaunay(const Delaunay& dt, VertexHandle v, const std::vector<CellHandle>& cells) {
  for (CellHandle c : cells) {
    if (!positively_oriented(dt, c)) return false;
    const int opposite_v = c->index(v);
    for (int i = 0; i < 4; ++i) {
      CellHandle n = c->neighbor(i);
      if (dt.is_infinite(n)) continue;
      // A facet through v lies between two cells of the star: tested from
      // one of them only (the test is symmetric, CGAL's symbolic
      // perturbation included).
      if (i != opposite_v && n < c) continue;
      // v moved onto that vertex: CGAL's symbolic perturbation has no answer
      // for a point on a cell's vertex (it asserts, where assertions are on).
      const CgalPoint& other = n->vertex(n->index(c))->point();
      if (other == v->point()) return false;
      if (dt.side_of_sphere(c, other, true) != CGAL::ON_UNBOUNDED_SIDE) return false;
    }
  }
  return true;
}

// Lawson flips that make the triangulation Delaunay again after v moved in
// place (every cell of its star still positively oriented, some facet near
// it no longer locally Delaunay). In 3D flips can get stuck where no flip
// applies (a facet whose two cells' union is not convex and whose edges
// have more than three cells); then every flip is undone, the cells' info
// put back, and false is returned, v still at its new point. `touched`: the
// cells the flips made or re-vertexed (alive); `dead`: those they deleted.
bool flip_to_delaunay(Delaunay& dt, const std::vector<CellHandle>& star, std::vector<CellHandle>& touched,
                      std::vector<CellHandle>& dead) {
  constexpr std::size_t kMostFlips = 64;  // a move in place needs a handful
  auto& tds = dt.tds();
  struct Flip {
    bool two_three;  // 2-3: made edge (key[0], key[1]); 3-2: made facet key
    std::array<VertexHandle, 3> key;
  };
  std::vector<Flip> log;
  // Facets to test, as (cell, vertices): a later flip can re-vertex or delete
  // the cell, and then re-lists the facet if it still exists.
  struct Pending {
    CellHandle cell;
    std::array<VertexHandle, 3> facet;
  };
  std::vector<Pending> pending, stuck;
  touched.clear();  // made or re-vertexed by the flips kept
  dead.clear();     // deleted by 3-2 flips (until a 2-3 flip makes a cell there again)
  auto list_facets = [&](CellHandle c, const std::vector<CellHandle>& skip_towards) {
    for (int i = 0; i < 4; ++i)
      if (std::find(skip_towards.begin(), skip_towards.end(), c->neighbor(i)) == skip_towards.end())
        pending.push_back({c, {c->vertex((i + 1) & 3), c->vertex((i + 2) & 3), c->vertex((i + 3) & 3)}});
  };
  for (CellHandle c : star) list_facets(c, {});
  // The info of each original cell a flip is about to change, by its
  // corners: an undo puts it back on the cell with those corners, so that a
  // failed attempt leaves everything as it was.
  std::vector<std::pair<std::array<VertexHandle, 4>, CellInfo>> saved;
  auto save = [&](CellHandle c) {
    if (std::find(touched.begin(), touched.end(), c) != touched.end()) return;  // made by a flip: not original
    std::array<VertexHandle, 4> corners{c->vertex(0), c->vertex(1), c->vertex(2), c->vertex(3)};
    for (const auto& entry : saved)
      if (entry.first == corners) return;
    saved.push_back({corners, c->info()});
  };
  auto orientation = [](VertexHandle a, VertexHandle b, VertexHandle c, VertexHandle d) {
    return CGAL::orientation(a->point(), b->point(), c->point(), d->point());
  };
  auto undo = [&] {
    for (auto it = log.rbegin(); it != log.rend(); ++it) {
      CellHandle c;
      int i, j, k;
      bool undone = false;
      if (it->two_three) {
        undone = tds.is_edge(it->key[0], it->key[1], c, i, j) && tds.flip(c, i, j);
      } else {
        undone = tds.is_facet(it->key[0], it->key[1], it->key[2], c, i, j, k) && tds.flip(c, 6 - i - j - k);
      }
      assert(undone);  // the inverse of a flip just made always applies
      (void)undone;
    }
    for (const auto& [corners, info] : saved) {
      CellHandle c;
      int i0, i1, i2, i3;
      if (!tds.is_cell(corners[0], corners[1], corners[2], corners[3], c, i0, i1, i2, i3)) continue;
      // The corners may sit at other indices now: what depends on them is
      // found again (the serial order; the restricted facets, which a
      // changed cell has recomputed).
      c->info() = info;
      c->info().serials[0] = -1;
      c->info().restricted_facets = 0;
      c->info().changed = true;
    }
  };
  // The facet's index in c, if c is alive and has the three vertices; -1 else.
  auto facet_index = [&](const Pending& t) {
    if (std::find(dead.begin(), dead.end(), t.cell) != dead.end()) return -1;
    int missing = 6;
    for (VertexHandle w : t.facet) {
      if (!t.cell->has_vertex(w)) return -1;
      missing -= t.cell->index(w);
    }
    return missing;
  };
  auto violated = [&](CellHandle c, int f) {
    const CellHandle n = c->neighbor(f);
    if (dt.is_infinite(c) || dt.is_infinite(n)) return false;  // the hull: the bounding box's, which does not move
    return dt.side_of_sphere(c, n->vertex(n->index(c))->point(), true) == CGAL::ON_BOUNDED_SIDE;
  };
  // Flips facet f of c (not locally Delaunay) when a flip applies: 0 done,
  // 1 none applies, 2 a flip came out inverted (to be undone).
  auto flip = [&](CellHandle c, int f) {
    const CellHandle n = c->neighbor(f);
    const VertexHandle d = c->vertex(f), e = n->vertex(n->index(c));
    // The facet (a, b, x), oriented with d on its positive side.
    VertexHandle a = c->vertex((f + 1) & 3), b = c->vertex((f + 2) & 3), x = c->vertex((f + 3) & 3);
    if (orientation(a, b, x, d) != CGAL::POSITIVE) std::swap(a, b);
    // Segment de through the triangle's interior: a 2-3 flip. Past exactly
    // one of its edges, with that edge in three cells: a 3-2 flip.
    const CGAL::Orientation past[3] = {orientation(a, b, d, e), orientation(b, x, d, e), orientation(x, a, d, e)};
    int negative = 0, positives = 0, beyond = -1;
    for (int k = 0; k < 3; ++k) {
      negative += past[k] == CGAL::NEGATIVE;
      if (past[k] == CGAL::POSITIVE) ++positives, beyond = k;
    }
    if (negative == 3) {
      save(c), save(n);
      // de crosses the triangle, so it cannot be an edge already.
      tds.flip_flippable(c, f);
      log.push_back({true, {d, e, VertexHandle()}});
      // The three cells around the new edge de.
      std::vector<CellHandle> made;
      auto around = tds.incident_cells(c, c->index(d), c->index(e)), first = around;
      do made.push_back(around); while (++around != first);
      for (CellHandle m : made) {
        dead.erase(std::remove(dead.begin(), dead.end(), m), dead.end());
        touched.push_back(m);
      }
      for (CellHandle m : made)
        if (!positively_oriented(dt, m)) return 2;
      for (CellHandle m : made) list_facets(m, made);
      return 0;
    }
    if (positives != 1 || negative != 2) return 1;
    const VertexHandle ring[3] = {a, b, x};
    const VertexHandle p = ring[beyond], q = ring[(beyond + 1) % 3], r = ring[(beyond + 2) % 3];
    const int ip = c->index(p), iq = c->index(q);
    std::vector<CellHandle> made;
    auto around = tds.incident_cells(c, ip, iq), first = around;
    do made.push_back(around); while (++around != first);
    if (made.size() != 3) return 1;
    for (CellHandle m : made) save(m);
    // Three cells around pq, the ring r, d, e: the two new cells cannot
    // exist elsewhere.
    tds.flip_flippable(c, ip, iq);  // c is deleted, the other two re-vertexed
    log.push_back({false, {r, d, e}});
    dead.push_back(c);
    touched.erase(std::remove(touched.begin(), touched.end(), c), touched.end());
    made.erase(std::remove(made.begin(), made.end(), c), made.end());
    for (CellHandle m : made) touched.push_back(m);
    for (CellHandle m : made)
      if (!positively_oriented(dt, m)) return 2;
    for (CellHandle m : made) list_facets(m, made);
    return 0;
  };
  // A facet no flip applies to may become flippable, Delaunay or gone after
  // later flips: stuck facets are tried again while flips are being made.
  for (std::size_t flips_at_last_try = 0;;) {
    while (!pending.empty()) {
      const Pending t = pending.back();
      pending.pop_back();
      const int f = facet_index(t);
      if (f < 0 || !violated(t.cell, f)) continue;
      const int outcome = flip(t.cell, f);
      if (outcome == 2 || log.size() >= kMostFlips) {
        undo();
        return false;
      }
      if (outcome == 1) stuck.push_back(t);
    }
    if (stuck.empty()) return true;
    // A pass with no flip changed nothing: its stuck facets still are.
    if (log.size() == flips_at_last_try) break;
    flips_at_last_try = log.size();
    pending.swap(stuck);
  }
  undo();
  return false;
}

}  // namespace

bool move_vertex(Delaunay& dt, VertexHandle v, const Point3& p, std::vector<CellHandle>* changed, bool* same_cells) {
  const CgalPoint from = v->point(), to = to_cgal(p);
  thread_local std::vector<CellHandle> cells;
  cells.clear();
  dt.incident_cells(v, std::back_inserter(cells));
  // Most optimisation moves keep the connectivity: then only the point
  // changes, far cheaper than CGAL's removal and reinsertion.
  v->set_point(to);
  if (same_cells) *same_cells = false;
  if (still_delaunay(dt, v, cells)) {
    for (CellHandle c : cells) c->info().known = false, c->info().changed = true;
    if (changed) *changed = cells;
    if (same_cells) *same_cells = true;
    return true;
  }
  {
    // A move that keeps every cell positively oriented only needs flips to
    // be Delaunay again: far cheaper than CGAL's removal and reinsertion
    // (fandisk at 14,099 vertices: optimisation 5.1 -> 3.5 s, the same mesh).
    // 98% of such moves get there; the others are undone and reinserted.
    if (std::all_of(cells.begin(), cells.end(), [&](CellHandle c) { return positively_oriented(dt, c); })) {
      thread_local std::vector<CellHandle> touched, dead;
      if (flip_to_delaunay(dt, cells, touched, dead)) {
        // The star's surviving cells changed shape; the flips' cells also
        // have new vertices, but where their circumcentres were tested for
        // the inside flag still holds.
        if (changed) changed->clear();
        for (CellHandle c : cells)
          if (std::find(dead.begin(), dead.end(), c) == dead.end()) {
            c->info().known = false, c->info().changed = true;
            if (changed) changed->push_back(c);
          }
        std::vector<CellHandle> flipped;  // touched, once each, in the order the flips made them
        for (CellHandle c : touched)
          if (std::find(flipped.begin(), flipped.end(), c) == flipped.end()) flipped.push_back(c);
        for (CellHandle c : flipped) {
          CellInfo& info = c->info();
          info.known = info.angles_known = false;
          info.changed = true;
          info.serials[0] = -1;
          info.restricted_facets = 0;
          if (changed && std::find(cells.begin(), cells.end(), c) == cells.end()) changed->push_back(c);
        }
        return true;
      }
    }
  }
  v->set_point(from);
  std::vector<CellHandle> created;  // their info is new: not known
  if (dt.move_if_no_collision_and_give_new_cells(v, to, std::back_inserter(created)) != v) return false;
  if (changed) {
    created.erase(std::remove_if(created.begin(), created.end(), [&](CellHandle c) { return dt.is_infinite(c); }), created.end());
    *changed = std::move(created);
  }
  return true;
}

QualitySummary restricted_quality(const Delaunay& dt, double sliver_degrees) {
  QualitySummary q;
  for (CellHandle c : dt.finite_cell_handles()) {
    if (!c->info().inside) continue;
    auto [min, max] = dihedral_range(c);
    ++q.tetrahedra;
    q.slivers += min < sliver_degrees;
    q.min_dihedral = std::min(q.min_dihedral, min);
    q.max_dihedral = std::max(q.max_dihedral, max);
  }
  return q;
}

namespace {

// Whether moving crease vertex v from p to target would stretch an edge to a
// vertex along its crease (on the same crease, or a corner ending it) from
// within the size bound to past it: refinement would then split that edge.
// Letting NODT do so on the cube inserted about 18 of its 161 crease vertices.
bool stretches_crease_edge(const VertexInfo& info, const Point3& p, const Point3& target,
                           const std::vector<VertexHandle>& neighbours, const Domain& domain,
                           const ResolvedCriteria& criteria) {
  // Not in a domain with acute creases, whose tubes (refine.cpp) set the
  // spacing there: held crease vertices (on its 64- and 90-degree creases)
  // left a 52-degree prism with facets it could not refine.
  if (domain.has_crease_tubes()) return false;
  const Crease& crease = domain.features().creases[info.feature];
  for (VertexHandle w : neighbours) {
    const VertexInfo& other = w->info();
    const bool along = (other.site == Site::crease && other.feature == info.feature) ||
                       (other.site == Site::feature && !crease.cyclic &&
                        (other.feature == crease.vertices.front() || other.feature == crease.vertices.back()));
    if (!along) continue;
    const Point3 q = to_point(w->point());
    if (edge_size_ratio(p, q, criteria) <= 1 && edge_size_ratio(target, q, criteria) > 1) return true;
  }
  return false;
}

}  // namespace

PassResult nodt_pass(Delaunay& dt, const Domain& domain, double excellent_min, double excellent_max, bool measure,
                     const ResolvedCriteria* criteria) {
  const SizingField* sizing = criteria ? criteria->sizing : nullptr;
  const double approximation = criteria ? criteria->approximation : 0;
  PassResult result;
  std::vector<VertexHandle> vertices;
  for (VertexHandle v : dt.finite_vertex_handles())
    if (!fixed(v->info()) && !v->info().locked) vertices.push_back(v);
  sort_along_curve(vertices);
  std::vector<CellHandle> cells;  // buffers reused from vertex to vertex
  std::vector<BoundaryFacet> boundary;
  std::vector<VertexHandle> neighbours;
  for (VertexHandle v : vertices) {
    finite_incident_cells(dt, v, cells);
    for (CellHandle c : cells) classify(c, domain);
    double total = 0;
    Vector3 weighted{0, 0, 0};
    bool all_excellent = true;
    // With a varying size, each tetrahedron weighs its volume times the
    // density 1 / size³ at its centroid: unweighted, ODT spreads the sizes
    // back to uniform. The dynamic sizing (vertex sizes) comes first, then
    // the criteria's field.
    const bool dynamic = v->info().size > 0;
    double density_at_vertex = 1;
    if (dynamic || sizing) {
      const double h = dynamic ? v->info().size : (*sizing)(to_point(v->point()));
      density_at_vertex = 1 / (h * h * h);
    }
    for (CellHandle c : cells) {
      if (!c->info().inside) continue;
      double vol = volume(c);
      if (dynamic || sizing) {
        const std::array<VertexHandle, 4> corners = vertices_by_serial(c);  // sums in one order whatever the heap did
        double h = 0;
        if (dynamic) {
          for (VertexHandle w : corners) h += w->info().size > 0 ? w->info().size : v->info().size;
          h /= 4;
        } else {
          h = (*sizing)(to_point(CGAL::centroid(corners[0]->point(), corners[1]->point(), corners[2]->point(), corners[3]->point())));
        }
        vol /= h * h * h;
      }
      total += vol;
      weighted = add(weighted, scale(to_point(c->info().circumcenter), vol));
      all_excellent = all_excellent && excellent(c, excellent_min, excellent_max);
    }
    if (!(total > 0)) continue;
    if (all_excellent) {
      v->info().locked = true;
      ++result.locked;
      continue;
    }
    const Point3 p = to_point(v->point());
    Point3 target = scale(weighted, 1.0 / total);
    double after = -1;  // the patch facet error at the target, when measured
    if (v->info().site != Site::interior) {
      // Natural ODT: x* = (Σ|T| c_T − ½ B) / Σ|T|, B = 1/6 Σ N_pqr (|p−q|² + |p−r|²).
      Vector3 b{0, 0, 0};
      boundary_facets_at(dt, v, cells, domain, boundary);
      for (const BoundaryFacet& f : boundary) {
        const double spokes = std::pow(norm(sub(p, to_point(f.q->point()))), 2) + std::pow(norm(sub(p, to_point(f.r->point()))), 2);
        b = add(b, scale(f.inward_area_normal, spokes / 6));
      }
      target = onto_site(v->info(), sub(target, scale(b, 0.5 * density_at_vertex / total)), domain);
      if (off_crease_in_tube(v->info(), target, domain)) continue;
      if (approximation > 0 && v->info().site == Site::surface) {
        // The error before the move matters only when the one after is over the bound.
        after = patch_facet_error(v->info(), boundary, target, domain);
        if (after > kMoveApproximationFraction * approximation &&
            !keeps_facets_close(patch_facet_error_here(v->info(), boundary, p, domain), after, approximation))
          continue;
      }
    } else if (!domain.inside(target) || off_crease_in_tube(v->info(), target, domain)) {
      continue;
    }
    neighbours.clear();
    dt.finite_adjacent_vertices(v, std::back_inserter(neighbours));
    double shortest = std::numeric_limits<double>::infinity(), shortest_after = shortest, mean = 0;
    for (VertexHandle w : neighbours) {
      const double d = norm(sub(to_point(w->point()), p));
      shortest = std::min(shortest, d), mean += d;
      shortest_after = std::min(shortest_after, norm(sub(to_point(w->point()), target)));
    }
    mean /= double(std::max<std::size_t>(neighbours.size(), 1));
    // A vertex whose optimal position is within a small fraction of its
    // shortest edge has converged: lock it too, until a neighbour changes.
    if (norm(sub(target, p)) < kConverged * shortest) {
      v->info().locked = true;
      ++result.locked;
      continue;
    }
    if (v->info().site != Site::interior && shortest_after < 0.5 * shortest && shortest_after < kCollapseFraction * mean) continue;
    if (criteria && v->info().site == Site::crease && stretches_crease_edge(v->info(), p, target, neighbours, domain, *criteria))
      continue;
    bool same_cells = false;
    if (!move_vertex(dt, v, target, nullptr, &same_cells)) continue;
    ++result.moved;
    if (same_cells && after >= 0) {  // the same facets, measured at the target
      v->info().facet_error_key = facets_key(target, boundary);
      v->info().facet_error = after;
    }
    if (!same_cells) {  // new neighbours
      neighbours.clear();
      dt.finite_adjacent_vertices(v, std::back_inserter(neighbours));
    }
    for (VertexHandle w : neighbours) w->info().locked = false;
  }
  if (!measure) return result;
  std::vector<CellHandle> inside;
  for (CellHandle c : dt.finite_cell_handles()) {
    classify(c, domain);
    if (c->info().inside) inside.push_back(c);
  }
  sort_by_serials(inside);  // the same sum in every run
  for (CellHandle c : inside) {
    // ∫_T (f_PWL − |x|²) = |T| / 20 Σ_{i<j} |x_i − x_j|²
    double spokes = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) spokes += CGAL::squared_distance(c->vertex(i)->point(), c->vertex(j)->point());
    result.energy += volume(c) * spokes / 20;
    result.min_dihedral = std::min(result.min_dihedral, dihedral_range(c)[0]);
  }
  return result;
}

namespace {

// The elements rollback watches: those failing a criterion, and slivers
// (restricted tetrahedra with a dihedral angle under `sliver_degrees`).
std::vector<Failure> watched_failures(Delaunay& dt, const Domain& domain, const RestrictedDelaunay& restricted,
                                      const ResolvedCriteria& criteria, double sliver_degrees) {
  std::vector<Failure> failures = find_failures(dt, domain, restricted, criteria);
  for (CellHandle c : dt.finite_cell_handles()) {
    if (!c->info().inside || dihedral_range(c)[0] >= sliver_degrees) continue;
    const std::array<VertexHandle, 4> vertices = vertices_by_serial(c);
    failures.push_back({{vertices.begin(), vertices.end()}, {}});
    for (VertexHandle v : vertices) failures.back().serials.push_back(v->info().serial);
  }
  return failures;
}

}  // namespace

PositionSnapshot snapshot_positions(Delaunay& dt, const Domain& domain, const RestrictedDelaunay& restricted,
                                    const ResolvedCriteria& criteria, double sliver_degrees) {
  PositionSnapshot snapshot;
  for (VertexHandle v : dt.finite_vertex_handles()) {
    const auto serial = std::size_t(v->info().serial);
    if (snapshot.positions.size() <= serial) snapshot.positions.resize(serial + 1);
    snapshot.positions[serial] = v->point();
  }
  for (Failure& f : watched_failures(dt, domain, restricted, criteria, sliver_degrees)) snapshot.failing.insert(std::move(f.serials));
  return snapshot;
}

std::size_t roll_back_failures(Delaunay& dt, const Domain& domain, RestrictedDelaunay& restricted,
                               const ResolvedCriteria& criteria, double sliver_degrees, const PositionSnapshot& before) {
  constexpr int kRounds = 6;
  std::set<Index> restored;
  std::vector<VertexHandle> around, neighbours;
  for (int round = 0; round < kRounds; ++round) {
    restricted = restrict_to_domain(dt, domain, &restricted);
    around.clear();
    for (const Failure& f : watched_failures(dt, domain, restricted, criteria, sliver_degrees))
      if (!before.failing.count(f.serials)) around.insert(around.end(), f.vertices.begin(), f.vertices.end());
    if (around.empty()) return restored.size();
    if (round > 0) {  // failures left after the first undo: their neighbours too
      const std::size_t first = around.size();
      for (std::size_t i = 0; i < first; ++i) {
        neighbours.clear();
        dt.finite_adjacent_vertices(around[i], std::back_inserter(neighbours));
        around.insert(around.end(), neighbours.begin(), neighbours.end());
      }
    }
    std::sort(around.begin(), around.end(), [](VertexHandle a, VertexHandle b) { return a->info().serial < b->info().serial; });
    around.erase(std::unique(around.begin(), around.end()), around.end());
    std::size_t moved = 0;
    for (VertexHandle v : around) {
      const auto serial = std::size_t(v->info().serial);
      if (fixed(v->info()) || serial >= before.positions.size() || !before.positions[serial]) continue;
      const CgalPoint& p = *before.positions[serial];
      if (p == v->point() || !move_vertex(dt, v, to_point(p))) continue;
      v->info().locked = false;
      restored.insert(v->info().serial);
      ++moved;
    }
    if (moved == 0) return restored.size();
  }
  restricted = restrict_to_domain(dt, domain, &restricted);
  return restored.size();
}

void update_dynamic_sizing(Delaunay& dt, double lipschitz) {
  std::vector<VertexHandle> vertices;
  for (VertexHandle v : dt.finite_vertex_handles()) vertices.push_back(v);
  std::sort(vertices.begin(), vertices.end(), [](VertexHandle a, VertexHandle b) { return a->info().serial < b->info().serial; });
  // Serials are insertion counts (unique, non-negative): a table maps them
  // to positions. A binary search per corner kept this function at 6.2% of
  // a 140,000-vertex job's time (perf); with the table, 2.6%.
  assert(vertices.empty() || vertices.front()->info().serial >= 0);  // insert_vertex numbers every vertex
  std::vector<std::size_t> index_by_serial(vertices.empty() ? 0 : std::size_t(vertices.back()->info().serial) + 1, 0);
  for (std::size_t i = 0; i < vertices.size(); ++i) index_by_serial[std::size_t(vertices[i]->info().serial)] = i;
  auto index_of = [&](VertexHandle v) { return index_by_serial[std::size_t(v->info().serial)]; };
  // The edges of the restricted tetrahedra, once each, in serial order:
  // bucketed by their lower end (a counting sort), then each vertex's few
  // sorted (one sort of all the edges was 3% of a 20,000-vertex job, perf).
  std::vector<std::pair<std::size_t, std::size_t>> edges;
  {
    std::vector<std::size_t> first_of(vertices.size() + 1, 0), upper;
    auto for_each_cell_edge = [&](auto&& visit) {
      for (CellHandle c : dt.finite_cell_handles()) {
        if (!c->info().inside) continue;
        std::array<std::size_t, 4> ids;
        for (int i = 0; i < 4; ++i) ids[i] = index_of(c->vertex(i));
        for (int i = 0; i < 4; ++i)
          for (int j = i + 1; j < 4; ++j) visit(std::min(ids[i], ids[j]), std::max(ids[i], ids[j]));
      }
    };
    for_each_cell_edge([&](std::size_t a, std::size_t) { ++first_of[a + 1]; });
    for (std::size_t v = 0; v < vertices.size(); ++v) first_of[v + 1] += first_of[v];
    upper.resize(first_of.back());
    std::vector<std::size_t> fill(first_of.begin(), first_of.end() - 1);
    for_each_cell_edge([&](std::size_t a, std::size_t b) { upper[fill[a]++] = b; });
    for (std::size_t a = 0; a < vertices.size(); ++a) {
      const auto begin = upper.begin() + std::ptrdiff_t(first_of[a]), end = upper.begin() + std::ptrdiff_t(first_of[a + 1]);
      std::sort(begin, end);
      for (auto it = begin; it != end; ++it)
        if (it == begin || *it != *(it - 1)) edges.emplace_back(a, *it);
    }
  }

  const double unknown = std::numeric_limits<double>::infinity();
  std::vector<double> length_sum(vertices.size(), 0.0), size(vertices.size(), unknown);
  std::vector<int> edge_count(vertices.size(), 0);
  std::vector<std::size_t> first(vertices.size() + 1, 0);
  std::vector<double> lengths(edges.size());
  for (std::size_t e = 0; e < edges.size(); ++e) {
    const auto [a, b] = edges[e];
    lengths[e] = std::sqrt(CGAL::squared_distance(vertices[a]->point(), vertices[b]->point()));
    length_sum[a] += lengths[e], length_sum[b] += lengths[e];
    ++edge_count[a], ++edge_count[b];
  }
  for (std::size_t v = 0; v < vertices.size(); ++v) {
    if (edge_count[v] > 0) size[v] = length_sum[v] / edge_count[v];
    first[v + 1] = first[v] + std::size_t(edge_count[v]);
  }
  std::vector<std::pair<std::size_t, double>> neighbours(first.back());
  std::vector<std::size_t> fill(first.begin(), first.end() - 1);
  for (std::size_t e = 0; e < edges.size(); ++e) {
    const auto [a, b] = edges[e];
    neighbours[fill[a]++] = {b, lengths[e]};
    neighbours[fill[b]++] = {a, lengths[e]};
  }
  // Smallest sizes first (Dijkstra): each lowers its neighbours to h + K·|vw|.
  using Entry = std::pair<double, std::size_t>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> queue;
  for (std::size_t v = 0; v < vertices.size(); ++v)
    if (size[v] < unknown) queue.push({size[v], v});
  while (!queue.empty()) {
    const auto [h, v] = queue.top();
    queue.pop();
    if (h > size[v]) continue;
    for (std::size_t k = first[v]; k < first[v + 1]; ++k) {
      const auto [w, length] = neighbours[k];
      const double bound = h + lipschitz * length;
      if (bound < size[w]) size[w] = bound, queue.push({bound, w});
    }
  }
  for (std::size_t v = 0; v < vertices.size(); ++v) vertices[v]->info().size = size[v] < unknown ? size[v] : 0;
}

namespace {

// The slivers among the inside cells of `cells` (classified here), and their
// smallest dihedral angle.
struct SliverTally {
  std::size_t slivers = 0;
  double min_dihedral = 180;
};

SliverTally tally_slivers(const std::vector<CellHandle>& cells, const Domain& domain, double bound) {
  SliverTally q;
  for (CellHandle c : cells) {
    classify(c, domain);
    if (!c->info().inside) continue;
    const double min = dihedral_range(c)[0];
    q.slivers += min < bound;
    q.min_dihedral = std::min(q.min_dihedral, min);
  }
  return q;
}

struct LocalQuality : SliverTally {
  std::size_t boundary_facets = 0;
};

LocalQuality local_quality(const Delaunay& dt, VertexHandle v, const Domain& domain, double bound) {
  const std::vector<CellHandle> cells = finite_incident_cells(dt, v);
  LocalQuality q{tally_slivers(cells, domain, bound)};
  q.boundary_facets = boundary_facets_at(dt, v, cells, domain).size();
  return q;
}

double facet_error_at(const Delaunay& dt, VertexHandle v, const Domain& domain) {
  if (v->info().site != Site::surface) return 0;
  return patch_facet_error(v->info(), boundary_facets_at(dt, v, finite_incident_cells(dt, v), domain), to_point(v->point()), domain);
}

// A perturbation may stretch an edge to this much of the size: forbidding
// any stretch left slivers on the anchor.
constexpr double kPerturbedSizeRatio = 1.2;

// The longest edge at v over the size at its midpoint.
double longest_incident_edge_ratio(const Delaunay& dt, VertexHandle v, const ResolvedCriteria& criteria) {
  std::vector<VertexHandle> neighbours;
  dt.finite_adjacent_vertices(v, std::back_inserter(neighbours));
  const Point3 p = to_point(v->point());
  double ratio = 0;
  for (VertexHandle w : neighbours) {
    if (w->info().site == Site::box) continue;
    ratio = std::max(ratio, edge_size_ratio(p, to_point(w->point()), criteria));
  }
  return ratio;
}

// Whether every facet between an inside and an outside cell among `cells`
// (classified here) has its vertices on the surface: a move that breaks the
// Delaunay property reshapes cells away from the moved vertex too, and could
// bring an interior vertex onto the boundary.
// Whether facet i of the classified cell c lies between an inside and an
// outside cell (the neighbour is classified here).
bool on_inside_outside_border(const Delaunay& dt, CellHandle c, int i, const Domain& domain) {
  CellHandle n = c->neighbor(i);
  bool n_inside = false;
  if (!dt.is_infinite(n)) {
    classify(n, domain);
    n_inside = n->info().inside;
  }
  return n_inside != c->info().inside;
}

bool boundary_stays_on_surface(const Delaunay& dt, const std::vector<CellHandle>& cells, const Domain& domain) {
  for (CellHandle c : cells) classify(c, domain);
  for (CellHandle c : cells)
    for (int i = 0; i < 4; ++i) {
      if (!on_inside_outside_border(dt, c, i, domain)) continue;
      for (int k = 1; k < 4; ++k) {
        const Site site = c->vertex((i + k) % 4)->info().site;
        if (site == Site::interior || site == Site::box) return false;
      }
    }
  return true;
}

// The slivers among the inside cells incident to any of `vertices` or listed in `extra`.
SliverTally region_quality(const Delaunay& dt, const std::vector<VertexHandle>& vertices,
                           const std::vector<CellHandle>& extra, const Domain& domain, double bound) {
  std::vector<CellHandle> cells = extra;
  for (VertexHandle v : vertices) {
    std::vector<CellHandle> incident = finite_incident_cells(dt, v);
    cells.insert(cells.end(), incident.begin(), incident.end());
  }
  sort_by_serials(cells);
  cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
  return tally_slivers(cells, domain, bound);
}

// How far from the surface the farthest centroid of a boundary facet among
// `cells` lies, over the facets not on one patch (crease or feature
// vertices, or surface vertices of two patches). Nothing refines after the perturbation, and neither the
// patch facet error nor the disk test sees a facet folded across a crease:
// a move next to a 64-degree crease of a prism left its boundary 1% of the
// diagonal off the input.
double farthest_boundary_centroid(const Delaunay& dt, const std::vector<CellHandle>& cells, const Domain& domain) {
  double farthest = 0;
  for (CellHandle c : cells) {
    if (dt.is_infinite(c)) continue;
    classify(c, domain);
    for (int i = 0; i < 4; ++i) {
      // From either side: a reshaped cell that turned outside makes its
      // inside neighbour's facet a boundary facet.
      if (!on_inside_outside_border(dt, c, i, domain)) continue;
      // A facet on one patch is the patch facet error's (and refinement's)
      // business; the closest-point queries go to the few across creases.
      const VertexInfo& first = c->vertex((i + 1) % 4)->info();
      bool one_patch = first.site == Site::surface;
      for (int k = 2; k < 4 && one_patch; ++k) {
        const VertexInfo& other = c->vertex((i + k) % 4)->info();
        one_patch = other.site == Site::surface && other.feature == first.feature;
      }
      if (one_patch) continue;
      Point3 centroid{0, 0, 0};
      for (int k = 1; k < 4; ++k) centroid = add(centroid, scale(to_point(c->vertex((i + k) % 4)->point()), 1.0 / 3));
      farthest = std::max(farthest, norm(sub(domain.closest_on_surface(centroid).point, centroid)));
    }
  }
  return farthest;
}

// Whether v has boundary facets (cells classified).
bool on_boundary(const Delaunay& dt, VertexHandle v, const Domain& domain) {
  return !boundary_facets_at(dt, v, finite_incident_cells(dt, v), domain).empty();
}

// Whether a move must leave the boundary a disk around a vertex: everywhere
// but the bounding box's corners, except that without the manifold criterion
// creases and corners may join several fans (as in the refinement's disk
// condition, refine.cpp), so moves there are not held to it.
bool disk_required(const VertexInfo& info, bool manifold) {
  if (info.site == Site::box) return false;
  return manifold || (info.site != Site::crease && info.site != Site::feature);
}

// Whether the boundary facets at v form one closed fan, as on a manifold
// surface (true when there are none: `on_boundary` tells those apart).
bool boundary_fan_is_disk(const Delaunay& dt, VertexHandle v, const Domain& domain) {
  const std::vector<BoundaryFacet> facets = boundary_facets_at(dt, v, finite_incident_cells(dt, v), domain);
  if (facets.empty()) return true;
  if (facets.size() < 3) return false;
  // Each neighbour on the fan in exactly two facets, and one cycle through them all.
  std::vector<std::pair<VertexHandle, VertexHandle>> edges;
  for (const BoundaryFacet& f : facets) edges.push_back({f.q, f.r});
  VertexHandle first = edges[0].first, at = edges[0].second;
  std::vector<char> used(edges.size(), 0);
  used[0] = 1;
  for (std::size_t steps = 1; steps < edges.size(); ++steps) {
    std::size_t next = edges.size();
    for (std::size_t k = 0; k < edges.size(); ++k)
      if (!used[k] && (edges[k].first == at || edges[k].second == at)) {
        if (next != edges.size()) return false;  // a vertex on three facets: not a disk
        next = k;
      }
    if (next == edges.size()) return false;
    used[next] = 1;
    at = edges[next].first == at ? edges[next].second : edges[next].first;
  }
  return at == first;
}

// What a move that may retriangulate the boundary (an edge of it flips) must
// keep: the boundary vertices around it on the boundary, and the edges along
// a crease in the cells around it (a flip across a crease would cut it, and
// the disk and surface tests do not see that).
struct BoundaryGuard {
  std::vector<VertexHandle> on_boundary;
  std::vector<std::pair<VertexHandle, VertexHandle>> crease_edges;
};

// Whether an edge between these two vertices can lie along one crease: both
// on it, or one on it and the other a corner ending it, or two corners that a
// crease of no vertices between joins.
bool on_one_crease(const VertexInfo& a, const VertexInfo& b, const Domain& domain) {
  const auto& creases = domain.features().creases;
  auto ends = [&](Index crease, Index corner) {
    if (crease < 0 || std::size_t(crease) >= creases.size() || creases[crease].vertices.empty()) return false;
    return creases[crease].vertices.front() == corner || creases[crease].vertices.back() == corner;
  };
  if (a.site == Site::crease && b.site == Site::crease) return a.feature == b.feature;
  if (a.site == Site::crease && b.site == Site::feature) return ends(a.feature, b.feature);
  if (a.site == Site::feature && b.site == Site::crease) return ends(b.feature, a.feature);
  if (a.site == Site::feature && b.site == Site::feature && a.feature >= 0 && b.feature >= 0)
    for (std::size_t k = 0; k < creases.size(); ++k)
      if (ends(Index(k), a.feature) && ends(Index(k), b.feature)) return true;
  return false;
}

// `keep_creases`: also record the edges along a crease.
BoundaryGuard guard_around(const Delaunay& dt, const std::vector<VertexHandle>& centres, const Domain& domain,
                           bool keep_creases) {
  auto by_serial = [](VertexHandle a, VertexHandle b) { return a->info().serial < b->info().serial; };
  BoundaryGuard guard;
  std::vector<VertexHandle> nearby = centres;
  for (VertexHandle v : centres) {
    dt.finite_adjacent_vertices(v, std::back_inserter(nearby));
    if (!keep_creases) continue;
    for (CellHandle c : finite_incident_cells(dt, v))
      for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j) {
          VertexHandle a = c->vertex(i), b = c->vertex(j);
          if (!on_one_crease(a->info(), b->info(), domain)) continue;
          if (by_serial(b, a)) std::swap(a, b);
          guard.crease_edges.push_back({a, b});
        }
  }
  std::sort(nearby.begin(), nearby.end(), by_serial);
  nearby.erase(std::unique(nearby.begin(), nearby.end()), nearby.end());
  for (VertexHandle v : nearby)
    if (v->info().site != Site::box && on_boundary(dt, v, domain)) guard.on_boundary.push_back(v);
  std::sort(guard.crease_edges.begin(), guard.crease_edges.end(), [&](const auto& x, const auto& y) {
    return x.first->info().serial != y.first->info().serial ? by_serial(x.first, y.first) : by_serial(x.second, y.second);
  });
  guard.crease_edges.erase(std::unique(guard.crease_edges.begin(), guard.crease_edges.end()), guard.crease_edges.end());
  return guard;
}

bool guard_holds(const Delaunay& dt, const BoundaryGuard& guard, const Domain& domain) {
  for (VertexHandle v : guard.on_boundary)
    if (!on_boundary(dt, v, domain)) return false;
  CellHandle c;
  int i = 0, j = 0;
  for (const auto& [a, b] : guard.crease_edges)
    if (!dt.is_edge(a, b, c, i, j)) return false;
  return true;
}

// Tries per neighbour when breaking a sliver from outside.
constexpr int kOutsideTries = 100;

// The trial moves a perturbation may still make, shared by all its rounds,
// with a report to `progress` every few hundred (the slivers left as of the
// last round's count).
class MoveBudget {
 public:
  MoveBudget(std::size_t moves, Progress& progress) : total_(moves), progress_(progress) {}
  // Takes one move; false once none is left.
  bool take() {
    if (tried_ == total_) return false;
    if (++tried_ % kReportEvery == 0) {
      progress_.check_cancelled();
      report();
    }
    return true;
  }
  void report() const {
    progress_.report("perturbation", total_ > 0 ? double(tried_) / double(total_) : 0.0,
                     {{"moves", double(tried_)}, {"slivers", double(slivers_)}});
  }
  bool exhausted() const { return tried_ == total_; }
  std::size_t tried() const { return tried_; }
  void set_slivers(std::size_t slivers) { slivers_ = slivers; }

 private:
  static constexpr std::size_t kReportEvery = 256;
  std::size_t total_, tried_ = 0, slivers_ = 0;
  Progress& progress_;
};

// A sliver whose own vertices' moves could not remove it (typically all four
// on creases or on the surface, which only move along them) is broken from
// outside: a neighbouring vertex moved over the sliver's middle, about half
// the circumradius off its plane, is inside its circumsphere, so the sliver is
// no longer Delaunay and the cells that replace it have that vertex as apex.
// A move is kept when the slivers at the five vertices get fewer and none
// worse, the boundary stays on the surface and a manifold fan at every vertex
// the move touched (boundary vertices stay on it), and no edge outgrows the
// sizing. Returns the slivers broken.
std::size_t break_slivers_from_outside(Delaunay& dt, const Domain& domain, const ResolvedCriteria& criteria,
                                       double bound, std::mt19937_64& rng, const Progress& progress, MoveBudget& budget) {
  std::vector<CellHandle> sliver_cells;
  for (CellHandle c : dt.finite_cell_handles()) {
    classify(c, domain);
    if (c->info().inside && dihedral_range(c)[0] < bound) sliver_cells.push_back(c);
  }
  sort_by_serials(sliver_cells);
  std::vector<std::array<VertexHandle, 4>> slivers;  // by vertices: the moves destroy cells
  for (CellHandle c : sliver_cells) slivers.push_back(vertices_by_serial(c));
  auto by_serial = [](VertexHandle a, VertexHandle b) { return a->info().serial < b->info().serial; };
  std::normal_distribution<double> gauss(0, 1);
  std::vector<CellHandle> changed;
  std::size_t broken = 0;
  for (const auto& corners : slivers) {
    progress.check_cancelled();  // each sliver can take hundreds of moves
    if (budget.exhausted()) break;
    CellHandle cell;
    int i0, i1, i2, i3;
    if (!dt.is_cell(corners[0], corners[1], corners[2], corners[3], cell, i0, i1, i2, i3)) continue;  // gone already
    classify(cell, domain);
    if (!cell->info().inside || dihedral_range(cell)[0] >= bound) continue;
    const Point3 centre = to_point(cell->info().circumcenter);
    const double radius = norm(sub(centre, to_point(corners[0]->point())));
    // A sliver is a flat quadrilateral: its plane's normal is that of its two
    // crossing (opposite) edges, the pair whose cross product is longest.
    std::array<Point3, 4> x;
    for (int k = 0; k < 4; ++k) x[k] = to_point(corners[k]->point());
    const Point3 middle = scale(add(add(x[0], x[1]), add(x[2], x[3])), 0.25);
    Vector3 plane_normal{0, 0, 0};
    for (auto [a, b, c, d] : {std::array<int, 4>{0, 1, 2, 3}, {0, 2, 1, 3}, {0, 3, 1, 2}}) {
      const Vector3 n = cross(sub(x[b], x[a]), sub(x[d], x[c]));
      if (dot(n, n) > dot(plane_normal, plane_normal)) plane_normal = n;
    }
    plane_normal = normalized(plane_normal, {0, 0, 1});
    std::vector<VertexHandle> around;
    for (VertexHandle v : corners) dt.finite_adjacent_vertices(v, std::back_inserter(around));
    std::erase_if(around, [&](VertexHandle w) {
      return fixed(w->info()) || std::find(corners.begin(), corners.end(), w) != corners.end();
    });
    std::sort(around.begin(), around.end(), by_serial);
    around.erase(std::unique(around.begin(), around.end()), around.end());
    std::stable_sort(around.begin(), around.end(), [&](VertexHandle a, VertexHandle b) {
      return norm(sub(to_point(a->point()), centre)) < norm(sub(to_point(b->point()), centre));
    });
    bool done = false;
    for (VertexHandle w : around) {
      if (done) break;
      const std::vector<VertexHandle> watched{w, corners[0], corners[1], corners[2], corners[3]};
      const SliverTally before = region_quality(dt, watched, {}, domain, bound);
      // The vertices around that are on the boundary must stay on it. (Not
      // the edges along creases: a sliver of four vertices on one crease
      // goes only by losing one of its edges, and with them kept a
      // 119-vertex sphere the fuzzer moved about, left with hundreds of
      // slivers, went from 110 s to more than 5 minutes.)
      const BoundaryGuard guard = guard_around(dt, watched, domain, false);
      const double size_ratio_limit = std::max(kPerturbedSizeRatio, longest_incident_edge_ratio(dt, w, criteria));
      const Point3 origin = to_point(w->point());
      const double centroid_error = farthest_boundary_centroid(dt, finite_incident_cells(dt, w), domain);
      // Over the middle of the quadrilateral on w's side, about half the
      // radius off its plane: the cells that replace the sliver join w to its
      // facets, and are well shaped when w is that far from them.
      const Vector3 side = scale(plane_normal, dot(sub(origin, middle), plane_normal) < 0 ? -1.0 : 1.0);
      for (int t = 0; t < kOutsideTries && !done; ++t) {
        if (!budget.take()) return broken;
        const double spread = double(t) / kOutsideTries;
        const Vector3 jitter = {gauss(rng), gauss(rng), gauss(rng)};
        Point3 p = add(middle, scale(side, radius * (0.5 + 0.4 * (gauss(rng) * spread))));
        p = onto_site(w->info(), add(p, scale(jitter, 0.2 * radius * spread)), domain);
        if (w->info().site == Site::interior && !domain.inside(p)) continue;
        if (off_crease_in_tube(w->info(), p, domain)) continue;
        if (!move_vertex(dt, w, p, &changed)) continue;
        const SliverTally after = region_quality(dt, watched, changed, domain, bound);
        bool keep = after.slivers < before.slivers && after.min_dihedral >= before.min_dihedral &&
                    boundary_stays_on_surface(dt, changed, domain) &&
                    longest_incident_edge_ratio(dt, w, criteria) <= size_ratio_limit &&
                    farthest_boundary_centroid(dt, changed, domain) <= std::max(centroid_error, criteria.approximation);
        // The boundary may be retriangulated around the sliver, but must stay a
        // manifold surface at every vertex the move touched.
        if (keep) {
          std::vector<VertexHandle> touched = watched;
          for (CellHandle c : changed)
            for (int k = 0; k < 4; ++k) touched.push_back(c->vertex(k));
          std::sort(touched.begin(), touched.end(), by_serial);
          touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
          for (VertexHandle v : touched)
            if (keep && !dt.is_infinite(v) && disk_required(v->info(), criteria.manifold)) keep = boundary_fan_is_disk(dt, v, domain);
          keep = keep && guard_holds(dt, guard, domain);
        }
        if (keep) {
          done = true;
          ++broken;
        } else {
          move_vertex(dt, w, origin, &changed);
          for (CellHandle c : changed) classify(c, domain);
        }
      }
    }
  }
  return broken;
}

// The inside cells with a dihedral angle under `bound` (classifying the cells moves left unknown).
std::size_t count_slivers(const Delaunay& dt, const Domain& domain, double bound) {
  std::size_t slivers = 0;
  for (CellHandle c : dt.finite_cell_handles()) {
    classify(c, domain);
    slivers += c->info().inside && dihedral_range(c)[0] < bound;
  }
  return slivers;
}

// What a perturbation round holds its moves to, beyond the checks every move passes.
struct RoundRules {
  bool hold_facets;    // the facets on the vertex's patch stay within ε
  bool flip_boundary;  // the boundary may be retriangulated around the vertex (its facet count there may change)
};
constexpr RoundRules kHeldRound{.hold_facets = true, .flip_boundary = false};
constexpr RoundRules kFreeRound{.hold_facets = false, .flip_boundary = true};

// One round of perturbation: each vertex of a sliver, in serial order, tries
// up to `tries` random moves, growing from a small step to 30% of its
// shortest edge, and keeps those that remove incident slivers (or raise their
// smallest angle) under the checks below and `rules`. A sliver whose four
// vertices are on the surface, two of its faces on the boundary, goes only by
// a move that flips an edge of the boundary: without `flip_boundary` the
// boundary facets at the vertex must stay as many.
void perturbation_round(Delaunay& dt, const Domain& domain, const ResolvedCriteria& criteria, double bound_degrees,
                        int tries, RoundRules rules, std::mt19937_64& rng, PerturbResult& result, const Progress& progress,
                        MoveBudget& budget) {
  const bool hold_facets = rules.hold_facets, flip_boundary = rules.flip_boundary;
  std::vector<CellHandle> changed;
  std::vector<VertexHandle> touched;
  std::normal_distribution<double> gauss(0, 1);
  std::vector<VertexHandle> candidates;
  for (CellHandle c : dt.finite_cell_handles()) {
    classify(c, domain);
    if (!c->info().inside || dihedral_range(c)[0] >= bound_degrees) continue;
    for (int i = 0; i < 4; ++i)
      if (!fixed(c->vertex(i)->info())) candidates.push_back(c->vertex(i));
  }
  std::sort(candidates.begin(), candidates.end(),
            [](VertexHandle a, VertexHandle b) { return a->info().serial < b->info().serial; });
  candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
  for (VertexHandle v : candidates) {
    progress.check_cancelled();  // up to `tries` moves each
    if (budget.exhausted()) break;
    LocalQuality before = local_quality(dt, v, domain, bound_degrees);
    if (before.slivers == 0) continue;
    // A move may not make an edge longer than the sizing allows.
    const double size_ratio_limit = std::max(kPerturbedSizeRatio, longest_incident_edge_ratio(dt, v, criteria));
    const Point3 origin = to_point(v->point());
    double facet_error = hold_facets ? facet_error_at(dt, v, domain) : 0;
    double centroid_error = farthest_boundary_centroid(dt, finite_incident_cells(dt, v), domain);
    BoundaryGuard guard = flip_boundary ? guard_around(dt, {v}, domain, true) : BoundaryGuard{};
    const double reach = shortest_incident_edge(dt, v);
    bool improved = false;
    for (int t = 0; t < tries && before.slivers > 0; ++t) {
      if (!budget.take()) break;
      Vector3 direction = normalized({gauss(rng), gauss(rng), gauss(rng)}, {1, 0, 0});
      const double step = reach * 0.3 * double(t + 1) / tries;  // small first, then wider
      Point3 p = onto_site(v->info(), add(to_point(v->point()), scale(direction, step)), domain);
      if (v->info().site == Site::interior && !domain.inside(p)) continue;
      if (off_crease_in_tube(v->info(), p, domain)) continue;
      const Point3 previous = to_point(v->point());
      if (!move_vertex(dt, v, p, &changed)) continue;
      LocalQuality after = local_quality(dt, v, domain, bound_degrees);
      const bool better = after.slivers < before.slivers ||
                          (after.slivers == before.slivers && after.min_dihedral > before.min_dihedral);
      bool keep = better && (flip_boundary || after.boundary_facets == before.boundary_facets) &&
                  boundary_stays_on_surface(dt, changed, domain) &&
                  longest_incident_edge_ratio(dt, v, criteria) <= size_ratio_limit;
      // Nothing refines after the perturbation: the boundary must stay a disk
      // around every vertex the move touched (a move on the rotor pinched
      // two fans together at one vertex, with the facet count unchanged).
      if (keep) {
        touched.assign(1, v);
        for (CellHandle c : changed)
          for (int k = 0; k < 4; ++k) touched.push_back(c->vertex(k));
        std::sort(touched.begin(), touched.end(), [](VertexHandle a, VertexHandle b) { return a->info().serial < b->info().serial; });
        touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
        for (VertexHandle w : touched)
          if (keep && !dt.is_infinite(w) && disk_required(w->info(), criteria.manifold)) keep = boundary_fan_is_disk(dt, w, domain);
        keep = keep && (!flip_boundary || guard_holds(dt, guard, domain));
      }
      const double facet_error_after = keep && hold_facets ? facet_error_at(dt, v, domain) : 0;
      const double centroid_error_after = keep ? farthest_boundary_centroid(dt, changed, domain) : 0;
      if (keep && (!hold_facets || keeps_facets_close(facet_error, facet_error_after, criteria.approximation, 1.0)) &&
          centroid_error_after <= std::max(centroid_error, criteria.approximation)) {
        before = after;
        facet_error = facet_error_after;
        centroid_error = farthest_boundary_centroid(dt, finite_incident_cells(dt, v), domain);
        if (flip_boundary) guard = guard_around(dt, {v}, domain, true);
        improved = true;
      } else {
        move_vertex(dt, v, previous, &changed);
        for (CellHandle c : changed) classify(c, domain);
      }
    }
    if (improved && norm(sub(to_point(v->point()), origin)) > 0) ++result.vertices_moved;
  }
}

}  // namespace

std::size_t perturbation_move_budget(std::size_t vertices) {
  return std::max(kPerturbationMovesAtLeast, kPerturbationMovesPerVertex * vertices);
}

PerturbResult perturb_slivers(Delaunay& dt, const Domain& domain, const ResolvedCriteria& criteria, double bound_degrees,
                              std::mt19937_64& rng, Progress& progress, std::optional<std::size_t> move_budget) {
  // Tries per vertex: 30 in the first round, then 300. Most slivers go
  // within a few dozen tries, while a stubborn one used all 300 of a first
  // round (61% of the elephant's tries, 1.6 of its 3.8 s); now only the few
  // left after it get the long search. (300 in the later rounds, not 100:
  // with 100 in every round, fandisk kept one tetrahedron at 14.8 degrees
  // and couplingdown one at 9.9.)
  constexpr int kFirstTries = 30, kTries = 300, kHeldRounds = 4, kCycles = 3;
  constexpr int kLastTries = 3000;
  constexpr std::size_t kLastRoundSlivers = 16, kLastTriesInAll = 24000;
  PerturbResult result;
  std::size_t slivers = count_slivers(dt, domain, bound_degrees);
  result.slivers_before = slivers;
  MoveBudget budget(move_budget.value_or(perturbation_move_budget(dt.number_of_vertices())), progress);
  budget.set_slivers(slivers);
  budget.report();  // the stage begins
  auto recount = [&] {
    slivers = count_slivers(dt, domain, bound_degrees);
    budget.set_slivers(slivers);
  };
  // Rounds that keep the facets within ε: the first (short) one, then more
  // while they remove slivers.
  for (int round = 0; round < kHeldRounds && slivers > 0 && !budget.exhausted(); ++round) {
    progress.check_cancelled();
    perturbation_round(dt, domain, criteria, bound_degrees, round == 0 ? kFirstTries : kTries, kHeldRound, rng, result, progress, budget);
    const std::size_t before = slivers;
    recount();
    if (slivers >= before && round > 0) break;  // stalled
  }
  // Then the angle bound comes first: a round that may move a facet of the
  // vertex's patch past ε (its circumcentre; centroids still stay within ε)
  // and flip edges of the boundary, and slivers broken from outside
  // (breaking one can make a neighbour breakable, or movable by its own
  // vertices: another cycle follows a cycle that broke some).
  for (int cycle = 0; cycle < kCycles && slivers > 0 && !budget.exhausted(); ++cycle) {
    progress.check_cancelled();
    // Flips only for a few slivers, as in the last round: they are for the
    // stubborn ones, and cost a guard each try.
    const RoundRules rules{.hold_facets = false, .flip_boundary = slivers <= kLastRoundSlivers};
    perturbation_round(dt, domain, criteria, bound_degrees, kTries, rules, rng, result, progress, budget);
    recount();
    std::size_t broken = 0;
    for (int round = 0; round < 2 && slivers > 0 && !budget.exhausted(); ++round) {
      const std::size_t now_broken = break_slivers_from_outside(dt, domain, criteria, bound_degrees, rng, progress, budget);
      broken += now_broken;
      recount();
      if (now_broken == 0) break;
    }
    result.broken_from_outside += broken;
    if (broken == 0) break;
  }
  // A few slivers the cycles left get one long search (facets not held to
  // ε, as in the cycles): the elephant with seed 2 kept one at 14.0 degrees
  // after them, and 3,000 tries moved it past 15 in no measurable time. Only
  // a few, and the tries shared out (at most kLastTriesInAll): on a mesh left
  // with many, this would be the slow part.
  if (slivers > 0 && slivers <= kLastRoundSlivers && !budget.exhausted()) {
    progress.check_cancelled();
    const int tries = int(std::min<std::size_t>(kLastTries, kLastTriesInAll / (4 * slivers)));
    perturbation_round(dt, domain, criteria, bound_degrees, std::max(tries, kTries), kFreeRound, rng, result, progress, budget);
    recount();
  }
  result.slivers_after = slivers;
  result.moves_tried = budget.tried();
  result.out_of_moves = budget.exhausted() && slivers > 0;
  return result;
}

}  // namespace varimesh::tetmesh
