#pragma once
// The BLAS library's own threads. CHOLMOD's supernodal factorizations run on
// BLAS, and OpenBLAS (Debian's libopenblas0-pthread) keeps a thread pool of
// its own whose idle threads spin and yield. Next to the job's TBB threads
// on a small machine they take cores the job wants: the 5,000-quad bunny
// spent 30% of its time in the kernel that way.

namespace varimesh {

// Sets how many threads the BLAS library runs, when it offers a setter
// (OpenBLAS); does nothing otherwise. Process-wide. Holds for the pthreads
// build of OpenBLAS that scripts/install-deps.sh installs (the OpenMP build
// takes its thread count from OpenMP at each call instead).
void set_blas_threads(int threads);

}  // namespace varimesh
