#pragma once
// Section 2.3.2.5-2.3.2.7: variational partitioning. Lloyd iterations that
// alternate distortion-minimising flooding and proxy fitting, with proxy
// insertion, deletion (cheapest simulated merge) and teleportation.
#include <optional>
#include <vector>

#include "approximate/proxies.h"
#include "common/progress.h"
#include "mesh/adjacency.h"

namespace varimesh::approximate {

struct PartitionOptions {
  Metric metric = Metric::L21;
  std::optional<std::size_t> proxies;  // target k
  std::optional<double> tolerance;     // or: add proxies until normalized_energy <= tolerance
  int max_iterations = 30;             // Lloyd iterations after seeding
  double convergence = 1e-4;           // stop when the relative energy change is below this
  bool teleportation = true;
  int teleport_interval = 5;           // iterations between teleportation attempts
  int seeding_relaxations = 2;         // Lloyd steps after each round of proxy insertion
  int boundary_refinement_passes = 3;  // after each flooding: move boundary faces to a better-fitting neighbour
  int polish_passes = 10;              // boundary passes on the final partition
  // Lloyd steps, and the floodings after teleportations, flood anew only the
  // faces near those the last flooding moved or the teleportation changed
  // (false: every Lloyd step floods every face).
  bool local_lloyd = true;
};

struct Partition {
  std::vector<Index> face_label;  // region of each face, 0..proxies.size()-1
  std::vector<Proxy> proxies;     // relative to FaceGeometry::origin
  std::vector<double> region_error;
  double energy = 0;              // Σ E(R_i, P_i)
  double normalized_energy = 0;   // energy / area (L2,1), energy / (area · diagonal²) (L2)
  std::vector<double> energy_per_iteration;
  int iterations = 0;
  int teleports = 0;
  int local_floodings = 0;  // Lloyd steps flooded only near the faces the step before moved
  int local_repairs = 0;    // of those, steps whose pieces cut off from a region's seed went to its neighbours
};

// `components`: component[f] from face_components(), `component_count` of them;
// every component gets at least one proxy.
Partition partition_mesh(const FaceGeometry& faces, const TriangleAdjacency& adjacency,
                         const std::vector<Index>& component, std::size_t component_count,
                         double bbox_diagonal, const PartitionOptions& options, Progress& progress);

// One flooding from the given seed faces (seed i grows region i), exposed for tests.
std::vector<Index> flood(const FaceGeometry& faces, const TriangleAdjacency& adjacency,
                         const std::vector<Index>& seeds, const std::vector<Proxy>& proxies, Metric metric,
                         CancelPoller& poller);

}  // namespace varimesh::approximate
