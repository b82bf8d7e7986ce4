#pragma once
// Last stage of the tiling: near singularities the integer grid can fold, which
// leaves a few quads with a reflex or flat corner, no area, or facing against
// the surface. Their vertices (and, if needed, the rings around them) are
// moved on the input surface, each move raising the worst corner around the
// vertex without adding a bad quad there, until every corner turns the right
// way. Connectivity is unchanged.
#include <cstddef>

#include "mesh/types.h"

namespace varimesh {
class ClosestPoints;
}

namespace varimesh::quadrangulate {

struct Untangling {
  std::size_t bad_before = 0;  // faces with a corner sine below the target, or facing against the surface
  std::size_t bad_after = 0;
  std::size_t moves = 0;
};

// Corners turning by more than this sine (about 3 degrees) count as sound.
constexpr double kSoundCornerSine = 0.05;

// A face's area vector (Newell's formula): its normal times twice its area
// when planar.
Vector3 newell_normal(const PolygonMesh& tiling, std::size_t face);

// The worst corner of each face: the sine of its angle, signed by the face's
// own (Newell) normal; -1 for a face without area. Exposed for tests.
double worst_corner_sine(const PolygonMesh& tiling, std::size_t face);

// `surface`: the input the tiling approximates; moved vertices stay on it
// (`closest`: its closest-point queries when the caller has them built, else
// built here if a face needs untangling). Boundary vertices do not move.
Untangling untangle_faces(PolygonMesh& tiling, const TriangleMesh& surface, const ClosestPoints* closest = nullptr,
                          int max_rounds = 40);

// Tangential smoothing after the untangling: `iterations` sweeps move each
// free vertex to the closest point on the input of the mean of its edge
// neighbours, kept only when every face around it stays sound (corner sines
// above the untangling's target). Quads become squarer (on eight at 5,000
// quads the mean corner deviation went from 8.7 to 5.2 degrees in a driver
// run) at almost no cost in distance, as every vertex stays on the input.
// Vertices on the tiling's boundary, and on its creases (incident faces whose
// normals differ by more than `feature_angle_degrees`), stay put. Returns the
// moves made.
std::size_t relax_vertices(PolygonMesh& tiling, const ClosestPoints& surface, int iterations, double feature_angle_degrees);

// After the relaxation: a tiling with its vertices on the input lies inside
// it wherever the input is convex (and outside where concave), by up to a
// face's sag at the face centres. Each sweep moves every free vertex by half
// the sum of its own offset to the input and the mean offset of its faces'
// centres, which settles where a vertex is as far on one side as its faces'
// centres are on the other: the largest distance roughly halves (bunny at
// 5,000 quads: 0.67% to 0.46% of the diagonal). Crease vertices move too:
// the largest distances sit at sharp rims and tips (kept in place, the
// bunny stays at 0.67%). Boundary vertices stay put; a move that leaves a
// face unsound is undone. Returns the vertices moved.
std::size_t fit_to_surface(PolygonMesh& tiling, const ClosestPoints& surface, int sweeps);

}  // namespace varimesh::quadrangulate
