#include "reconstruct/dual.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cmath>
#include <compare>

#include "mesh/vector_math.h"

namespace varimesh::reconstruct {
namespace {

Point3 circumcenter(const Point3& a, const Point3& b, const Point3& c) {
  Vector3 ab = sub(b, a), ac = sub(c, a), n = cross(ab, ac);
  double d = 2 * dot(n, n);
  if (!(d > 0)) return scale(add(add(a, b), c), 1.0 / 3.0);
  Vector3 t = add(scale(cross(n, ab), dot(ac, ac)), scale(cross(ac, n), dot(ab, ab)));
  return add(a, scale(t, 1.0 / d));
}

Point3 circumcenter(const Point3& a, const Point3& b, const Point3& c, const Point3& d) {
  Vector3 ab = sub(b, a), ac = sub(c, a), ad = sub(d, a);
  double det = 2 * dot(ab, cross(ac, ad));
  if (!(std::abs(det) > 0)) return scale(add(add(a, b), add(c, d)), 0.25);
  Vector3 t = add(add(scale(cross(ac, ad), dot(ab, ab)), scale(cross(ad, ab), dot(ac, ac))), scale(cross(ab, ac), dot(ad, ad)));
  return add(a, scale(t, 1.0 / det));
}

double orient(const Point3& p, const Point3& q, const Point3& r, const Point3& s) {
  return dot(sub(q, p), cross(sub(r, p), sub(s, p)));
}

// Moments of the tetrahedron (a, b, c, d) with signed volume v, about the origin.
void add_tetrahedron(CellMoments& m, const Point3& a, const Point3& b, const Point3& c, const Point3& d, double v) {
  Point3 s = add(add(a, b), add(c, d));
  m.volume += v;
  for (int i = 0; i < 3; ++i) m.first[i] += v * s[i] / 4;
  const Point3* corner[4] = {&a, &b, &c, &d};
  const int row[6] = {0, 0, 0, 1, 1, 2}, col[6] = {0, 1, 2, 1, 2, 2};
  for (int k = 0; k < 6; ++k) {
    double sum = s[row[k]] * s[col[k]];
    for (const Point3* x : corner) sum += (*x)[row[k]] * (*x)[col[k]];
    m.second[k] += v / 20 * sum;
  }
}

// The four vertex orders (p, q, r, s) of a tetrahedron's (edge, face) pairs
// seen from vertex p = 0..3: q the other end of the edge, r the third vertex
// of the face, s the fourth vertex.
constexpr int kOthers[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};

}  // namespace

std::vector<CellMoments> voronoi_cell_moments(const TetComplex& complex, std::size_t count) {
  std::vector<CellMoments> cells(count);
  // Serial over tetrahedra: each adds into up to four cells.
  for (const auto& tet : complex.tets) {
    if (tet[0] >= Index(count) && tet[1] >= Index(count) && tet[2] >= Index(count) && tet[3] >= Index(count)) continue;
    const Point3* x[4];
    for (int i = 0; i < 4; ++i) x[i] = &complex.positions[tet[i]];
    const Point3 center = circumcenter(*x[0], *x[1], *x[2], *x[3]);
    for (int p = 0; p < 4; ++p) {
      if (tet[p] >= Index(count)) continue;
      for (int j = 0; j < 3; ++j) {
        int q = kOthers[p][j];
        Point3 mid = scale(add(*x[p], *x[q]), 0.5);
        for (int k = 0; k < 3; ++k) {
          int r = kOthers[p][k];
          if (r == q) continue;
          int s = 6 - p - q - r;
          Point3 face = circumcenter(*x[p], *x[q], *x[r]);
          double sign = orient(*x[p], *x[q], *x[r], *x[s]) > 0 ? 1.0 : -1.0;
          double v = sign * orient(*x[p], mid, face, center) / 6;
          add_tetrahedron(cells[tet[p]], *x[p], mid, face, center, v);
        }
      }
    }
  }
  return cells;
}

EdgeGraph edge_graph(const TetComplex& complex) {
  struct Piece {
    std::uint64_t key;
    double area;
  };
  const std::size_t tet_count = complex.tets.size();
  std::vector<Piece> pieces(6 * tet_count);
  std::vector<double> tet_volume(tet_count);
  tbb::parallel_for(std::size_t(0), tet_count, [&](std::size_t t) {
    const auto& tet = complex.tets[t];
    const Point3* x[4];
    for (int i = 0; i < 4; ++i) x[i] = &complex.positions[tet[i]];
    const Point3 center = circumcenter(*x[0], *x[1], *x[2], *x[3]);
    tet_volume[t] = std::abs(orient(*x[0], *x[1], *x[2], *x[3])) / 6;
    int e = 0;
    for (int p = 0; p < 4; ++p)
      for (int q = p + 1; q < 4; ++q, ++e) {
        Point3 mid = scale(add(*x[p], *x[q]), 0.5);
        Vector3 direction = normalized(sub(*x[q], *x[p]), {0, 0, 0});
        double area = 0;
        for (int r = 0; r < 4; ++r) {
          if (r == p || r == q) continue;
          int s = 6 - p - q - r;
          Point3 face = circumcenter(*x[p], *x[q], *x[r]);
          double sign = orient(*x[p], *x[q], *x[r], *x[s]) > 0 ? 1.0 : -1.0;
          area += sign * 0.5 * dot(cross(sub(face, mid), sub(center, mid)), direction);
        }
        Index a = std::min(tet[p], tet[q]), b = std::max(tet[p], tet[q]);
        pieces[6 * t + std::size_t(e)] = {(std::uint64_t(a) << 32) | std::uint64_t(b), area};
      }
  });
  // Ties broken by the area itself, so that each edge's pieces are summed in
  // one order whatever the threads did (parallel_sort is not stable). The
  // IEEE total order keeps the comparison a strict weak order even when a
  // near-flat tetrahedron's circumcentre makes an area NaN.
  tbb::parallel_sort(pieces.begin(), pieces.end(), [](const Piece& x, const Piece& y) {
    return x.key < y.key || (x.key == y.key && std::strong_order(x.area, y.area) < 0);
  });

  EdgeGraph g;
  for (std::size_t i = 0; i < pieces.size();) {
    std::size_t j = i;
    double area = 0;
    for (; j < pieces.size() && pieces[j].key == pieces[i].key; ++j) area += pieces[j].area;
    Index a = Index(pieces[i].key >> 32), b = Index(pieces[i].key & 0xffffffffu);
    g.edges.push_back({a, b});
    g.dual_area.push_back(area);
    g.length.push_back(norm(sub(complex.positions[b], complex.positions[a])));
    i = j;
  }
  g.vertex_volume.assign(complex.vertex_count(), 0.0);
  for (std::size_t t = 0; t < tet_count; ++t)
    for (Index v : complex.tets[t]) g.vertex_volume[v] += tet_volume[t] / 4;
  return g;
}

}  // namespace varimesh::reconstruct
