#pragma once
// The domain as the mesher probes it (section 2.5.2.10): inside tests,
// segment/surface intersections, and projections onto the surface and onto
// the creases, all by AABB trees over the input triangles and crease segments.
// CGAL stays behind this header.
#include <atomic>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include "mesh/types.h"
#include "tetmesh/features.h"

namespace varimesh::tetmesh {

struct SurfaceHit {
  Point3 point;
  Index face;  // input face
};

class Domain {
 public:
  // `element_size`: the smallest longest edge the mesh may ask for, if
  // known; it sets how coarse the grid below may be.
  Domain(const TriangleMesh& surface, const Features& features, double element_size = 0);
  // The domain keeps references to both: temporaries would dangle.
  Domain(TriangleMesh&&, const Features&, double = 0) = delete;
  Domain(const TriangleMesh&, Features&&, double = 0) = delete;
  ~Domain();
  Domain(const Domain&) = delete;
  Domain& operator=(const Domain&) = delete;

  // By the sign against the angle-weighted pseudo-normal of the closest face,
  // edge or vertex (Bærentzen and Aanæs): one distance query, exact enough
  // for circumcentres, and needs the surface consistently oriented.
  // Most queries are answered by a lazily filled grid of signed distances:
  // a point within a node's distance of that node is on the node's side.
  // `clearance`, when given, receives a distance p can move without changing side.
  bool inside(const Point3& p, double* clearance = nullptr) const;
  // Every point where the segment [a, b] meets the surface.
  std::vector<SurfaceHit> intersections(const Point3& a, const Point3& b) const;
  SurfaceHit closest_on_surface(const Point3& p) const;
  // The closest point of crease `crease` (any crease when -1).
  Point3 closest_on_crease(const Point3& p, Index crease) const;
  // The closest point on any crease, and that crease; crease -1 when there are none.
  struct CreaseHit {
    Point3 point;
    Index crease = -1;
  };
  CreaseHit closest_crease(const Point3& p) const;
  // Tubes around acute creases (acute_crease_tubes in refine.cpp): per
  // crease a radius, 0 for none. Refinement and optimisation keep surface and
  // interior vertices out of the tube of the crease closest to them (near a
  // crease's end another crease can be closer: there the rule is weaker).
  void set_crease_tubes(std::vector<double> radius);
  double crease_tube(Index crease) const { return crease_tubes_.empty() || crease < 0 ? 0 : crease_tubes_[std::size_t(crease)]; }
  bool has_crease_tubes() const { return !crease_tubes_.empty(); }
  // Whether p lies inside the tube of its closest crease.
  bool in_crease_tube(const Point3& p) const;

  const TriangleMesh& surface() const { return surface_; }
  const Features& features() const { return features_; }
  // Segments of each crease, as pairs of input vertices, in order along it
  // (each starts where the last ended; a cyclic crease's last ends at its first).
  const std::vector<std::vector<std::array<Index, 2>>>& crease_segments() const { return crease_segments_; }

 private:
  const TriangleMesh& surface_;
  const Features& features_;
  std::vector<std::vector<std::array<Index, 2>>> crease_segments_;
  std::vector<double> crease_tubes_;  // empty: no crease has one
  std::vector<Vector3> face_normals_, vertex_pseudo_normals_;
  std::vector<std::array<Vector3, 3>> edge_pseudo_normals_;  // per face, edge i = (corner i, corner i+1)
  struct Closest {
    Point3 point;
    Index face = -1;
    double distance = std::numeric_limits<double>::infinity();
  };
  // A grid node's candidate face, with a lower bound on its distance from
  // the node (to the face's bounding sphere, rounded down to a float).
  struct NearFace {
    Index face;
    float bound;
  };
  // The closest point by the AABB tree, or among the candidates of the grid
  // node at `node`.
  Closest closest_exact(const Point3& p) const;
  Closest closest_among(const Point3& p, const std::vector<NearFace>& faces, const Point3& node) const;
  // The side of p against the pseudo-normal at its closest point.
  bool inside_of(const Point3& p, const Closest& closest) const;
  // A grid of signed distances, filled where queries land. A point within a
  // node's distance of it is on the node's side; the closest face of a point
  // near a node is among the node's candidates (the faces within the node's
  // distance plus a cell diagonal, nearest first), a few faces to test
  // instead of a tree to walk.
  struct InsideGrid {
    Point3 box_lo{0, 0, 0}, box_hi{0, 0, 0};  // the surface's bounding box
    Point3 origin{0, 0, 0};
    double spacing = 0;
    double coordinate_scale = 0;  // the largest coordinate magnitude: the scale of rounding errors
    std::array<long, 3> nodes{0, 0, 0};
    std::unique_ptr<std::atomic<float>[]> signed_distance;  // NaN until computed; negative inside
    // A lower bound on the distance, signed by the side, NaN until known:
    // the exact value, or one derived from a neighbouring node's (a node deep
    // inside or outside needs no closest-point query). Valid because the
    // surface is closed and consistently oriented (tetmesh rejects other
    // inputs): then a ball that misses the surface is all on one side.
    std::unique_ptr<std::atomic<float>[]> side_bound;
    std::unique_ptr<std::atomic<const std::vector<NearFace>*>[]> candidates;  // null until needed
    std::size_t size() const { return std::size_t(nodes[0] * nodes[1] * nodes[2]); }
  };
  // The node nearest p (grid indices, flat index, position); false when p is off the grid.
  bool nearest_node(const Point3& p, std::array<long, 3>& ijk, std::size_t& node, Point3& at) const;
  // A node's exact signed distance, computed on first use.
  float node_signed_distance(std::size_t node, const Point3& at) const;
  // The node nearest p and its signed distance; false when p is off the grid.
  bool grid_node(const Point3& p, std::size_t& node, Point3& at, double& signed_distance) const;
  // The node nearest p (false when p is off the grid) and a signed lower
  // bound on its distance: derived from a neighbour's when that one reaches
  // a spacing past the node, else the exact signed distance. Which one a
  // node gets depends on the order nodes are filled (threads), but both give
  // the same sides.
  bool grid_side(const Point3& p, std::size_t& node, Point3& at, double& side_bound) const;
  const std::vector<NearFace>& candidates(std::size_t node, const Point3& at, double distance) const;
  InsideGrid grid_;
  struct Trees;
  std::unique_ptr<Trees> trees_;
};

}  // namespace varimesh::tetmesh
