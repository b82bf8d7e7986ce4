#pragma once
// Denoising of the input points before the Voronoi-PCA pipeline: each point
// moves, along its local normal, onto the quadratic height function ("jet")
// fitted to its nearest neighbours.
//
// Why: section 2.2 fits f = iso exactly at the points (data term) and builds
// its Delaunay complex on them, so noise of the order of the point spacing
// becomes a band of vertices the level set must weave through. The tensors
// smooth the normals, not the positions.
#include <vector>

#include "mesh/types.h"

namespace varimesh::reconstruct {

// The median RMS height of each point's 16 nearest neighbours above the
// quadratic fitted to them, in units of `spacing`. On the shared models, clean
// samples measure 0.002 to 0.12 (curvature and facets, more when sparse);
// Gaussian noise of 0.5% of the diagonal measures 0.2 at 2K points and 0.4 at 20K.
double noise_level(const std::vector<Point3>& points, double spacing);

// The neighbourhoods of the jets: each point's jet is fitted to its
// `neighbours` nearest points, then to 1.5, 2, 3, ... times as many (up to
// `max_scale` times), and keeps the largest neighbourhood whose fit residual
// stays within `residual_growth` times the smallest one's. A larger
// neighbourhood averages out more noise; where the quadratic no longer fits
// (a thin part, a crease, curvature that varies), the residual grows and the
// point keeps a smaller one.
//
// Creases: the jets are then fitted again with each neighbour weighted by how
// well its first jet's normal agrees with the normal the point's own first jet
// expects there (taken half-way from the point's own normal; see
// side_affinity), the agreement falling off over `crease_degrees` (0: off;
// otherwise 1 to 90).
// A jet then keeps mostly to its side of a crease instead of rounding it off.
struct JetScales {
  int neighbours = 48;
  double max_scale = 3.0;
  double residual_growth = 1.2;
  double crease_degrees = 30;
};

// Each point moved along its local normal to the mean of its projections onto
// the jets of itself and its neighbours (those within its jet's neighbourhood),
// each weighted by its jet's precision and, with creases on, its side.
std::vector<Point3> smooth_by_local_jets(const std::vector<Point3>& points, const JetScales& scales);

}  // namespace varimesh::reconstruct
