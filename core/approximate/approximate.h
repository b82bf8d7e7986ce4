#pragma once
// Job kind `approximate`: Variational Shape Approximation (section 2.3).
// Pipeline: check the input, partition into k planar proxies by Lloyd
// iterations, then mesh the proxies into a concise triangle or polygon mesh.
#include <optional>
#include <vector>

#include "approximate/meshing.h"
#include "approximate/partition.h"
#include "common/progress.h"
#include "mesh/types.h"

namespace varimesh::approximate {

struct ApproximateOptions {
  PartitionOptions partition;
  MeshingOptions meshing;
  bool build_mesh = true;  // false: partition only (labels and proxies)
};

struct Approximation {
  Partition partition;          // proxies in the input's coordinates
  std::optional<Meshing> meshing;
  std::size_t components = 0;
};

// Throws InputError for an empty or non-manifold input (naming the first bad
// element), and for k above the face count or below the number of connected
// components. Returns the number of components.
std::size_t check_input(const TriangleMesh& mesh, const PartitionOptions& options);

// Runs check_input, then the pipeline.
Approximation approximate(const TriangleMesh& mesh, const ApproximateOptions& options, Progress& progress);

// L2,1 (or L2) energy of a face labelling with proxies fitted to it: the same
// measure for this project's output and any other tool's partition.
double partition_energy(const TriangleMesh& mesh, const std::vector<Index>& face_label, Metric metric);

}  // namespace varimesh::approximate
