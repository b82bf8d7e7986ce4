#pragma once
// Parallel loops that stay serial on small inputs, where waking the thread
// pool would cost more than the work.
#include <cstddef>

#include <tbb/parallel_for.h>

namespace varimesh {

// Runs body(i) for i in [0, n): in parallel when `parallel`, else in order.
template <typename Body>
void parallel_for_if(bool parallel, std::size_t n, Body&& body) {
  if (parallel) {
    tbb::parallel_for(std::size_t(0), n, body);
  } else {
    for (std::size_t i = 0; i < n; ++i) body(i);
  }
}

// Below this many faces, an algorithm's loops run serially.
constexpr std::size_t kParallelFaces = 20000;

}  // namespace varimesh
