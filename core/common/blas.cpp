#include "common/blas.h"

#include <dlfcn.h>

namespace varimesh {

void set_blas_threads(int threads) {
  // Looked up at run time: the BLAS behind CHOLMOD is whichever Debian's
  // alternatives select, and only OpenBLAS has this function.
  using Setter = void (*)(int);
  if (auto set = reinterpret_cast<Setter>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) set(threads);
}

}  // namespace varimesh
