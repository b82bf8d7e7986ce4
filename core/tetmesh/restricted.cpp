// Section 2.5.2.5: the restricted Delaunay triangulation. Tetrahedra whose
// circumcentre is inside the domain, facets whose dual Voronoi edge meets the
// surface, and edges whose dual Voronoi face meets a crease.
#include <algorithm>
#include <cassert>
#include <cmath>

#include <tbb/concurrent_vector.h>
#include <tbb/parallel_for.h>

#include "mesh/circumcenter.h"
#include "mesh/statistics.h"
#include "mesh/vector_math.h"
#include "tetmesh/triangulation.h"

namespace varimesh::tetmesh {

FacetKey facet_key(const Delaunay::Facet& facet) {
  FacetKey key;
  for (int i = 0, k = 0; i < 4; ++i)
    if (i != facet.second) key[k++] = facet.first->vertex(i);
  std::sort(key.begin(), key.end(), [](VertexHandle a, VertexHandle b) { return a->info().serial < b->info().serial; });
  return key;
}

EdgeKey edge_key(VertexHandle a, VertexHandle b) {
  return a->info().serial < b->info().serial ? EdgeKey{a, b} : EdgeKey{b, a};
}

namespace {

bool near_surface(CellHandle c) {
  for (int i = 0; i < 4; ++i)
    if (c->vertex(i)->info().site != Site::interior && c->vertex(i)->info().site != Site::box) return true;
  return false;
}

void record_crossing(VertexHandle v, VertexHandle w, const Point3& x, Index crease, RestrictedDelaunay& restricted) {
  const Point3 mid = scale(add(to_point(v->point()), to_point(w->point())), 0.5);
  const double error = norm(sub(x, mid));
  auto [it, inserted] = restricted.edges.try_emplace(edge_key(v, w), RestrictedEdge{x, error, crease});
  if (!inserted && error > it->second.error) it->second = {x, error, crease};
}

// Walks the Voronoi cells the segment [p, q] crosses, from the cell of v
// (which contains p): each crossing from the cell of v into that of w is a
// point of the dual face of the edge (v, w). Returns the cell it ended in:
// the one containing q, but for rounding or the step cap.
VertexHandle walk_crease_segment(const Delaunay& dt, VertexHandle v, const Point3& p, const Point3& q, Index crease,
                                 RestrictedDelaunay& restricted) {
  const Vector3 d = sub(q, p);
  double t = 0;
  std::vector<VertexHandle> neighbours;
  for (int step = 0; step < 100000; ++step) {
    neighbours.clear();
    dt.finite_adjacent_vertices(v, std::back_inserter(neighbours));
    const Point3 pv = to_point(v->point());
    double best_t = 1;
    VertexHandle next;
    for (VertexHandle w : neighbours) {
      const Point3 pw = to_point(w->point());
      const Vector3 vw = sub(pw, pv);
      const double denominator = 2 * dot(d, vw);
      if (!(denominator > 0)) continue;  // moving away from w's cell
      const double tw = (dot(pw, pw) - dot(pv, pv) - 2 * dot(p, vw)) / denominator;
      // Ties (the segment through a Voronoi edge) go to the lower serial, not to whichever CGAL lists first.
      if (tw > t && (tw < best_t || (tw == best_t && next != VertexHandle() && w->info().serial < next->info().serial)))
        best_t = tw, next = w;
    }
    if (next == VertexHandle()) return v;
    record_crossing(v, next, add(p, scale(d, best_t)), crease, restricted);
    v = next;
    t = best_t;
  }
  return v;
}

// Squared distances within this relative difference count as a tie.
constexpr double kTie = 1e-12;

// Where a segment starts on the face between two cells (the last segment
// ended there: on a polyline crease sampled evenly around one of its input
// vertices, that vertex is as near the two samples beside it), the crossing
// is at its very start, which the walk above (crossings after t = 0) and the
// last segment's (before t = 1) both miss. So before walking on from the
// last segment's cell v, the walk enters the cell of a neighbour as near p
// that the segment heads into (the lowest serial among several), recording
// the crossing at p. Without this, cube-meshed's creases lost the restricted
// edge between the two samples around their middle input vertex, and the
// disk condition inserted 33 crease points. Where v is not the nearest
// vertex to p after all (the last walk ended in the wrong cell: rounding, or
// its step cap), the walk starts afresh from the nearest vertex.
VertexHandle enter_cell_at(const Delaunay& dt, VertexHandle v, const Point3& p, const Point3& q, Index crease,
                           RestrictedDelaunay& restricted) {
  auto squared_distance_to_p = [&](VertexHandle u) {
    const Vector3 e = sub(p, to_point(u->point()));
    return dot(e, e);
  };
  const VertexHandle nearest = dt.nearest_vertex(to_cgal(p));
  if (squared_distance_to_p(nearest) < squared_distance_to_p(v) * (1 - kTie)) return nearest;
  const Vector3 d = sub(q, p);
  std::vector<VertexHandle> neighbours;
  for (int step = 0; step < 8; ++step) {
    neighbours.clear();
    dt.finite_adjacent_vertices(v, std::back_inserter(neighbours));
    const Point3 pv = to_point(v->point());
    const double own = squared_distance_to_p(v);
    VertexHandle next;
    for (VertexHandle w : neighbours) {
      if (!(dot(d, sub(to_point(w->point()), pv)) > 0) || squared_distance_to_p(w) > own * (1 + kTie)) continue;
      if (next == VertexHandle() || w->info().serial < next->info().serial) next = w;
    }
    if (next == VertexHandle()) break;
    record_crossing(v, next, p, crease, restricted);
    v = next;
  }
  return v;
}

// Walks a crease's segments (in order, each starting where the last ended:
// Domain::crease_segments), each from the cell the last one ended
// in (entered as above), and on a cyclic crease past the closing vertex into
// the first segment's cell. The first segment starts from the nearest vertex
// CGAL finds: an open crease's first point is a feature vertex, at distance
// 0; a cyclic crease's can be as near two vertices. (Before the walk went
// on from segment to segment, every segment started there, and a canonical
// choice among tied starts, the lowest serial, had taken anchor's boundary
// from 3.2 to 5.0 per mille of the input.)
void walk_crease(const Delaunay& dt, const std::vector<Point3>& positions, const std::vector<std::array<Index, 2>>& segments,
                 Index crease, RestrictedDelaunay& restricted) {
  if (segments.empty()) return;
  VertexHandle v = dt.nearest_vertex(to_cgal(positions[segments.front()[0]]));
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const Point3& p = positions[segments[i][0]];
    const Point3& q = positions[segments[i][1]];
    if (i > 0) v = enter_cell_at(dt, v, p, q, crease, restricted);
    v = walk_crease_segment(dt, v, p, q, crease, restricted);
  }
  if (segments.size() > 1 && segments.back()[1] == segments.front()[0])  // cyclic: the crossing at the closing vertex
    enter_cell_at(dt, v, positions[segments.front()[0]], positions[segments.front()[1]], crease, restricted);
}

// How far the circumcentre of a classified cell is from the surface, at
// least (0 when unknown): the clearance its inside test found, less how far
// the circumcentre has moved from where that test was made.
double circumcenter_clearance(CellHandle c) {
  const CellInfo& info = c->info();
  if (!(info.clearance > 0)) return 0;
  return std::max(0.0, 0.999 * info.clearance - std::sqrt(CGAL::squared_distance(info.circumcenter, info.tested_at)));
}

// Whether the segment between two cells' circumcentres surely misses the
// surface: both ends on one side, and the segment covered by the two balls
// around its ends that the surface stays out of. Spares the tree query for
// most facets near the surface whose cells are both inside (or outside).
bool dual_edge_misses_surface(CellHandle a, CellHandle b) {
  if (a->info().inside != b->info().inside) return false;
  const double ra = circumcenter_clearance(a), rb = circumcenter_clearance(b);
  if (!(ra > 0 && rb > 0)) return false;
  return std::sqrt(CGAL::squared_distance(a->info().circumcenter, b->info().circumcenter)) < ra + rb;
}

}  // namespace

RestrictedDelaunay restrict_to_domain(Delaunay& dt, const Domain& domain, const RestrictedDelaunay* previous) {
  std::vector<CellHandle> cells;
  cells.reserve(dt.number_of_finite_cells());
  for (CellHandle c : dt.finite_cell_handles())
    if (!c->info().known) cells.push_back(c);  // new cells, and cells a move reshaped
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells.size(), 512), [&](const tbb::blocked_range<std::size_t>& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      classify(cells[i], domain);
    }
  });

  // Facets: the dual edge joins the circumcentres of the two cells. Only
  // facets between cells of different sides, or next to a vertex on the
  // surface, can meet it.
  std::vector<Delaunay::Facet> candidates;
  for (const Delaunay::Facet& f : dt.finite_facets()) {
    CellHandle a = f.first, b = f.first->neighbor(f.second);
    if (dt.is_infinite(a) || dt.is_infinite(b)) continue;
    if (a->info().inside != b->info().inside || near_surface(a) || near_surface(b)) candidates.push_back(f);
  }
  // The restricted ones among them, in no particular order (the map below
  // orders them): a dense array of results for every candidate cost more to
  // clear than the lookups it served.
  tbb::concurrent_vector<std::pair<Delaunay::Facet, RestrictedFacet>> found;
  const Features& features = domain.features();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, candidates.size(), 256), [&](const tbb::blocked_range<std::size_t>& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      const auto& [cell, index] = candidates[i];
      CellHandle other = cell->neighbor(index);
      // Two cells unchanged since the last call: the dual edge is the same,
      // and the cell's flags say whether that call found the facet.
      if (previous && !cell->info().changed && !other->info().changed) {
        if (cell->info().restricted_facets & (1u << index)) {
          const auto it = previous->facets.find(facet_key(candidates[i]));
          assert(it != previous->facets.end());  // the flags are the last call's: `previous` must be its result
          if (it != previous->facets.end()) found.push_back({candidates[i], it->second});
        }
        continue;
      }
      if (dual_edge_misses_surface(cell, other)) continue;
      // Which of the two cells CGAL lists the facet from depends on memory
      // layout; the segment's direction (and so the rounding of its
      // intersections) must not.
      const bool forward = serial_key(cell) < serial_key(other);
      std::vector<SurfaceHit> hits = domain.intersections(to_point((forward ? cell : other)->info().circumcenter),
                                                          to_point((forward ? other : cell)->info().circumcenter));
      if (hits.empty()) continue;
      // Corners in serial order, for the same reason.
      const FacetKey key = facet_key({cell, index});
      // A collinear facet has its centre at infinity: as far off as can be.
      const std::optional<Point3> center =
          triangle_circumcenter(to_point(key[0]->point()), to_point(key[1]->point()), to_point(key[2]->point()));
      RestrictedFacet r;
      r.error = -1;
      for (const SurfaceHit& hit : hits) {
        double e = center ? norm(sub(hit.point, *center)) : std::numeric_limits<double>::infinity();
        if (e > r.error) r = {hit.point, e, features.face_patch[hit.face]};
      }
      found.push_back({candidates[i], r});
    }
  });
  for (CellHandle c : dt.finite_cell_handles()) c->info().restricted_facets = 0;
  RestrictedDelaunay restricted;
  for (const auto& [facet, r] : found) {
    restricted.facets.emplace(facet_key(facet), r);
    const auto& [cell, index] = facet;
    cell->info().restricted_facets |= static_cast<unsigned char>(1u << index);
    const CellHandle other = cell->neighbor(index);
    other->info().restricted_facets |= static_cast<unsigned char>(1u << other->index(cell));
  }

  const auto& segments = domain.crease_segments();
  const auto& positions = domain.surface().positions;
  for (std::size_t c = 0; c < segments.size(); ++c) walk_crease(dt, positions, segments[c], Index(c), restricted);
  for (CellHandle c : dt.finite_cell_handles()) c->info().changed = false;
  return restricted;
}

namespace {

// Sorting a cell's four vertices by serial on every use (every circumcentre,
// volume, key and loop over a vertex's cells) took a tenth of a tetmesh job.
const CellInfo& with_serial_order(CellHandle cell) {
  CellInfo& info = cell->info();
  if (info.serials[0] < 0) {
    std::array<unsigned char, 4> order{0, 1, 2, 3};
    std::sort(order.begin(), order.end(),
              [&](unsigned char a, unsigned char b) { return cell->vertex(a)->info().serial < cell->vertex(b)->info().serial; });
    info.serial_order = order;
    for (int k = 0; k < 4; ++k) info.serials[k] = cell->vertex(order[k])->info().serial;
  }
  assert(cell->vertex(info.serial_order[0])->info().serial == info.serials[0] &&
         cell->vertex(info.serial_order[1])->info().serial == info.serials[1] &&
         cell->vertex(info.serial_order[2])->info().serial == info.serials[2] &&
         cell->vertex(info.serial_order[3])->info().serial == info.serials[3]);
  return info;
}

}  // namespace

std::array<VertexHandle, 4> vertices_by_serial(CellHandle cell) {
  const auto& order = with_serial_order(cell).serial_order;
  return {cell->vertex(order[0]), cell->vertex(order[1]), cell->vertex(order[2]), cell->vertex(order[3])};
}

std::array<Index, 4> serial_key(CellHandle cell) { return with_serial_order(cell).serials; }

void sort_by_serials(std::vector<CellHandle>& cells) {
  // The four serials packed into one 128-bit key (each plus one, so -1
  // sorts first), which orders as the serials do lexicographically and
  // compares in one step. Called for every vertex's cells: a buffer, so
  // that those calls do not allocate (the few large calls, over all cells,
  // free theirs).
  using Key = unsigned __int128;
  thread_local std::vector<std::pair<Key, CellHandle>> keyed;
  keyed.clear();
  keyed.reserve(cells.size());
  for (CellHandle c : cells) {
    const std::array<Index, 4> serials = serial_key(c);
    Key key = 0;
    for (Index serial : serials) key = (key << 32) | Key(std::uint32_t(serial + 1));
    keyed.push_back({key, c});
  }
  std::sort(keyed.begin(), keyed.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (std::size_t i = 0; i < cells.size(); ++i) cells[i] = keyed[i].second;
  if (keyed.capacity() > 4096) std::vector<std::pair<Key, CellHandle>>().swap(keyed);
}

void classify(CellHandle c, const Domain& domain) {
  if (c->info().known) return;
  const std::array<VertexHandle, 4> v = vertices_by_serial(c);
  const CgalPoint &p = v[0]->point(), &q = v[1]->point(), &r = v[2]->point(), &s = v[3]->point();
  CgalPoint center = has_circumcenter(p, q, r, s) ? CGAL::circumcenter(p, q, r, s) : CGAL::centroid(p, q, r, s);
  if (!std::isfinite(center.x()) || !std::isfinite(center.y()) || !std::isfinite(center.z()))  // numerically flat too
    center = CGAL::centroid(p, q, r, s);
  c->info().circumcenter = center;
  CellInfo& info = c->info();
  const double margin = 0.999 * info.clearance;  // for rounding
  if (!(margin > 0 && CGAL::squared_distance(info.circumcenter, info.tested_at) < margin * margin)) {
    info.inside = domain.inside(to_point(info.circumcenter), &info.clearance);
    info.tested_at = info.circumcenter;
  }
  info.angles_known = false;  // measured when first asked for: most cells' angles never are before they change
  info.known = true;
}

std::array<double, 2> dihedral_range(CellHandle cell) {
  CellInfo& info = cell->info();
  if (info.known && info.angles_known) return {double(info.min_dihedral), double(info.max_dihedral)};
  const std::array<VertexHandle, 4> v = vertices_by_serial(cell);
  const auto [min, max] =
      varimesh::dihedral_range(to_point(v[0]->point()), to_point(v[1]->point()), to_point(v[2]->point()), to_point(v[3]->point()));
  if (!info.known) return {min, max};
  // Kept as floats, as a classified cell's angles always were.
  info.min_dihedral = float(min);
  info.max_dihedral = float(max);
  info.angles_known = true;
  return {double(info.min_dihedral), double(info.max_dihedral)};
}

}  // namespace varimesh::tetmesh
