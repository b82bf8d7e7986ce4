#pragma once
// The weights of the terms of the constraint matrix B (see operators.h).

namespace varimesh::reconstruct {

struct EnergyWeights {
  // ε: the small L2 term that conditions B. Volume-weighted, so larger values
  // (measured: 1e-3) pin f to 0 in the huge far-field cells, where the level
  // set then breaks into spurious sheets.
  double l2 = 1e-5;
  // μ_fit: favours f = 0 on the input points. Without it, a bump that peaks on
  // the points (its gradient is as aligned as a step's) competes with the step.
  double data_fit = 1.0;
  double laplacian = 0.0;   // μ_Δ: the Dirichlet term of splines under tension
};

}  // namespace varimesh::reconstruct
