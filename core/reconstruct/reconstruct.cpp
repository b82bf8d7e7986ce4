#include "reconstruct/reconstruct.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>

#include "common/blas.h"
#include "common/error.h"
#include "mesh/vector_math.h"
#include "reconstruct/contour.h"
#include "reconstruct/delaunay.h"
#include "reconstruct/denoise.h"
#include "reconstruct/dual.h"
#include "reconstruct/eigen_solve.h"
#include "reconstruct/operators.h"
#include "reconstruct/neighbours.h"
#include "reconstruct/surface_mesher.h"
#include "mesh/adjacency.h"

namespace varimesh::reconstruct {
namespace {

constexpr std::size_t kMinimumPoints = 10;
constexpr std::size_t kMaximumPoints = 4'000'000;
// The largest jet neighbourhood (denoise_neighbours x denoise_max_scale): the
// kd-tree queries and fits grow with it, and beyond this it spans whole parts.
constexpr int kMaximumJetNeighbours = 1024;
constexpr std::size_t kSpherePoints = 200;
constexpr double kSphereRadius = 1.0;  // in bounding-box diagonals, from the box centre
constexpr double kRefinementMargin = 0.1;  // the refined box extends the points' box by this much of its diagonal
constexpr double kSupportReach = 3;        // in average spacings: surface components farther from every point are dropped
// Sparse inputs get the Steiner budget of this many points. A 2,000-point
// elephant's thin parts need about 750 Steiner points before f orients them
// (20 wrong normals of 2,000 at 500, 6 at 750).
constexpr std::size_t kMinBudgetedPoints = 3000;

// The distinct points, each with one input point it came from.
struct DistinctPoints {
  std::vector<Point3> positions;
  std::vector<Index> first_input;  // an input point per distinct one
};

DistinctPoints distinct_points(const std::vector<Point3>& points) {
  std::vector<Index> order(points.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](Index a, Index b) { return points[a] < points[b] || (points[a] == points[b] && a < b); });
  DistinctPoints d;
  for (std::size_t i = 0; i < order.size(); ++i) {
    if (i == 0 || points[order[i]] != points[order[i - 1]]) {
      d.positions.push_back(points[order[i]]);
      d.first_input.push_back(order[i]);
    }
  }
  return d;
}

// `moved`, except that points moved onto one another keep their `original`
// (distinct) positions: the complex needs one vertex per point.
std::vector<Point3> distinct_or_original(std::vector<Point3> moved, const std::vector<Point3>& original) {
  std::vector<Index> order(moved.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](Index a, Index b) { return moved[a] < moved[b]; });
  std::vector<Index> collided;
  for (std::size_t i = 1; i < order.size(); ++i)
    if (moved[order[i]] == moved[order[i - 1]]) collided.insert(collided.end(), {order[i - 1], order[i]});
  for (Index i : collided) moved[i] = original[i];
  return moved;
}

// Ratio of the smallest to the largest spread of the points (PCA).
double flatness(const std::vector<Point3>& points) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += Eigen::Vector3d(p[0], p[1], p[2]);
  mean /= double(points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : points) {
    Eigen::Vector3d d = Eigen::Vector3d(p[0], p[1], p[2]) - mean;
    cov += d * d.transpose();
  }
  Eigen::Vector3d values = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvalues();
  return values[2] > 0 ? std::sqrt(std::max(0.0, values[0]) / values[2]) : 0.0;
}

double median(std::vector<double> values) {
  auto mid = values.begin() + std::ptrdiff_t(values.size() / 2);
  std::nth_element(values.begin(), mid, values.end());
  return *mid;
}

// The checks of check_points; returns the distinct points they computed.
DistinctPoints checked_distinct_points(const PointSet& points, const ReconstructOptions& options) {
  if (points.size() > kMaximumPoints)
    throw InputError("too_many_points", "reconstruct accepts at most " + std::to_string(kMaximumPoints) + " points, got " +
                                            std::to_string(points.size()), at_field("input"));
  for (std::size_t i = 0; i < points.size(); ++i)
    for (double x : points.positions[i])
      if (!std::isfinite(x))
        throw InputError("non_finite", "point " + std::to_string(i) + " has a non-finite coordinate", at_element("point", std::int64_t(i)));
  DistinctPoints d = distinct_points(points.positions);
  if (d.positions.size() < kMinimumPoints)
    throw InputError("too_few_points", "reconstruct needs at least " + std::to_string(kMinimumPoints) +
                                           " distinct points, got " + std::to_string(d.positions.size()), at_field("input"));
  if (const double thickness = flatness(d.positions); thickness < 1e-6) {
    char text[256];
    std::snprintf(text, sizeof text,
                  "the points lie on one plane or line: their thinnest spread is %.2g of their widest (at least 1e-6 is "
                  "needed), so they bound no volume; a few points far from the others also give this",
                  thickness);
    throw InputError("degenerate_points", text, at_field("input"));
  }
  if (points.has_normals() && points.normals.size() != points.size())
    throw InputError("bad_normals", "the point set has " + std::to_string(points.normals.size()) + " normals for " +
                                        std::to_string(points.size()) + " points", at_field("input"));
  if (options.use_input_normals && !points.has_normals())
    throw InputError("missing_normals", "use_input_normals needs a point set with normals", at_field("params.use_input_normals"));
  const double largest_jet = options.denoise.scales.neighbours * std::max(1.0, options.denoise.scales.max_scale);
  if (options.denoise.mode != Denoising::off && largest_jet > kMaximumJetNeighbours)
    throw InputError("invalid_parameter",
                     "denoise_neighbours x denoise_max_scale = " + std::to_string(long(largest_jet)) +
                         " neighbours per jet, more than the " + std::to_string(kMaximumJetNeighbours) + " allowed",
                     at_field("params.denoise_max_scale"));
  const double crease = options.denoise.scales.crease_degrees;
  if (!(crease == 0 || (crease >= 1 && crease <= 90)))  // under 1 degree every neighbour would drop out
    throw InputError("invalid_parameter", "denoise_crease_angle must be 0 (off) or between 1 and 90 degrees",
                     at_field("params.denoise_crease_angle"));
  return d;
}

// A few vertices (`per_component` to twice as many) of each sizeable component of the
// marching-tetrahedra level set: seeds that let the surface mesher find every
// component.
std::vector<Point3> level_set_seeds(const TriangleMesh& level_set, std::size_t per_component) {
  TriangleAdjacency adjacency = build_adjacency(level_set);
  std::vector<Index> component;
  std::size_t count = face_components(adjacency, component);
  std::vector<std::vector<Index>> faces(count);
  for (std::size_t t = 0; t < level_set.triangles.size(); ++t) faces[component[t]].push_back(Index(t));
  std::size_t largest = 0;
  for (const auto& list : faces) largest = std::max(largest, list.size());
  std::vector<Point3> seeds;
  for (const auto& list : faces) {
    if (list.size() < std::max<std::size_t>(8, largest / 100)) continue;
    std::size_t step = std::max<std::size_t>(1, list.size() / per_component);
    for (std::size_t i = 0; i < list.size(); i += step) seeds.push_back(level_set.positions[level_set.triangles[list[i]][0]]);
  }
  return seeds;
}

// At most `limit` of the points, one per cell of a uniform grid, each the point
// nearest its cell's centroid: the vertices the function is solved on when the
// input is too large to factor. `spacing` (the points' average spacing) sets the
// first cell size, which then grows until few enough cells are occupied.
std::vector<Index> representative_subset(const std::vector<Point3>& points, std::size_t limit, double spacing) {
  std::vector<Index> all(points.size());
  std::iota(all.begin(), all.end(), 0);
  if (points.size() <= limit || limit == 0) return all;
  auto key_of = [](const Point3& p, double cell) {
    std::uint64_t key = 0;
    for (int k = 0; k < 3; ++k) key = (key << 21) | (std::uint64_t(std::floor((p[k] + 1.0) / cell)) & 0x1FFFFF);
    return key;
  };
  double cell = spacing * std::sqrt(double(points.size()) / double(limit));
  std::vector<std::pair<std::uint64_t, Index>> keyed(points.size());
  for (int attempt = 0;; ++attempt) {
    for (std::size_t i = 0; i < points.size(); ++i) keyed[i] = {key_of(points[i], cell), Index(i)};
    std::sort(keyed.begin(), keyed.end());
    std::size_t occupied = 0;
    for (std::size_t i = 0; i < keyed.size(); ++i) occupied += i == 0 || keyed[i].first != keyed[i - 1].first;
    if (occupied <= limit || attempt == 20) break;
    cell *= std::max(1.02, std::sqrt(double(occupied) / double(limit)));  // occupied cells of a surface ~ 1 / cell²
  }
  std::vector<Index> chosen;
  for (std::size_t first = 0; first < keyed.size();) {
    std::size_t last = first;
    Point3 centroid{0, 0, 0};
    while (last < keyed.size() && keyed[last].first == keyed[first].first) centroid = add(centroid, points[keyed[last++].second]);
    centroid = scale(centroid, 1.0 / double(last - first));
    Index best = keyed[first].second;
    for (std::size_t i = first; i < last; ++i)
      if (norm(sub(points[keyed[i].second], centroid)) < norm(sub(points[best], centroid))) best = keyed[i].second;
    chosen.push_back(best);
    first = last;
  }
  std::sort(chosen.begin(), chosen.end());
  return chosen;
}

// Drops the components of the surface none of whose vertices lies within
// `reach` of an input point: level-set pieces the data does not support.
std::size_t drop_unsupported_components(TriangleMesh& surface, const std::vector<Point3>& points, double reach) {
  TriangleAdjacency adjacency = build_adjacency(surface);
  std::vector<Index> component;
  const std::size_t count = face_components(adjacency, component);
  std::vector<double> distance = nearest_distances(points, surface.positions);
  std::vector<char> supported(count, 0);
  for (std::size_t t = 0; t < surface.triangles.size(); ++t)
    for (Index v : surface.triangles[t]) supported[component[t]] |= distance[v] <= reach;
  TriangleMesh kept;
  std::vector<Index> new_index(surface.positions.size(), -1);
  for (std::size_t t = 0; t < surface.triangles.size(); ++t) {
    if (!supported[component[t]]) continue;
    std::array<Index, 3> tri{};
    for (int k = 0; k < 3; ++k) {
      Index v = surface.triangles[t][k];
      if (new_index[v] < 0) {
        new_index[v] = Index(kept.positions.size());
        kept.positions.push_back(surface.positions[v]);
      }
      tri[k] = new_index[v];
    }
    kept.triangles.push_back(tri);
  }
  surface = std::move(kept);
  return count - std::size_t(std::count(supported.begin(), supported.end(), 1));
}

// Coordinates where the points' bounding box is centred at 0 with diagonal 1.
struct UnitFrame {
  Point3 center{0, 0, 0}, lo_unit{0, 0, 0}, hi_unit{0, 0, 0};
  double diagonal = 1;

  explicit UnitFrame(const std::vector<Point3>& points) {
    Point3 lo = points.at(0), hi = lo;
    for (const auto& p : points)
      for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], p[k]), hi[k] = std::max(hi[k], p[k]);
    center = scale(add(lo, hi), 0.5);
    diagonal = norm(sub(hi, lo));
    lo_unit = to_unit(lo);
    hi_unit = to_unit(hi);
  }
  Point3 to_unit(const Point3& p) const { return scale(sub(p, center), 1.0 / diagonal); }
  Point3 from_unit(const Point3& p) const { return add(scale(p, diagonal), center); }
};

// The tensors n nᵀ of the given normals (use_input_normals).
PointTensors tensors_from_normals(const std::vector<Vector3>& normals) {
  PointTensors t;
  for (const Vector3& normal : normals) {
    Vector3 u = normalized(normal, {0, 0, 1});
    t.tensor.push_back({u[0] * u[0], u[0] * u[1], u[0] * u[2], u[1] * u[1], u[1] * u[2], u[2] * u[2]});
    t.direction.push_back(u);
  }
  t.anisotropy.assign(normals.size(), 1.0);
  t.neighbours.assign(normals.size(), 0);
  return t;
}

// f on the complex's vertices, signed so that it grows outwards, and its
// median over the input points (the iso-value).
struct ImplicitFunction {
  Eigen::VectorXd f;
  double iso = 0;
};

// Stages 4 and 5. `located`: the input points in the complex, when they are
// not its first `point_count` vertices.
ImplicitFunction solve_implicit_function(const TetComplex& complex, const PointTensors& tensors,
                                         const std::vector<Barycentric>& located, std::size_t point_count,
                                         const EnergyWeights& weights, Progress& progress, Reconstruction& r) {
  progress.report("assembly", 0.35, {{"vertices", double(complex.vertex_count())}, {"tetrahedra", double(complex.tets.size())}});
  EdgeGraph graph = edge_graph(complex);
  Energies energies = assemble_energies(complex, graph, tensors.tensor, weights, located);
  r.matrix_nonzeros = std::size_t(energies.constraint.nonZeros());
  progress.check_cancelled();

  ProgressRange solve_progress(progress, 0.4, 0.85);
  EigenSolution solution = largest_generalized_eigenvector(energies.anisotropic_dirichlet, energies.constraint, solve_progress);
  r.eigenvalue = solution.eigenvalue;
  r.eigen_residual = solution.residual;
  r.eigen_iterations = solution.iterations;
  r.operator_applications = solution.operations;
  r.factor_nonzeros = solution.factor_nonzeros;

  ImplicitFunction out;
  out.f = std::move(solution.vector);
  Eigen::VectorXd& f = out.f;
  std::vector<double> at_points(point_count);
  for (std::size_t i = 0; i < point_count; ++i) at_points[i] = located.empty() ? f[Eigen::Index(i)] : located[i].of(f);
  out.iso = median(at_points);
  const std::size_t sphere_begin = complex.point_count, sphere_end = complex.point_count + complex.sphere_count;
  // The eigenvector's sign is arbitrary: choose it so that the bounding sphere
  // lies above the iso-value.
  double outside = 0;
  for (std::size_t v = sphere_begin; v < sphere_end; ++v) outside += f[Eigen::Index(v)] - out.iso;
  if (outside < 0) {
    f = -f;
    out.iso = -out.iso;
  }
  r.iso_value = out.iso;
  // Outside the complex is outside the shape: keeping the bounding-sphere points
  // (the hull's vertices) above the iso-value closes every level set.
  for (std::size_t v = sphere_begin; v < sphere_end; ++v)
    f[Eigen::Index(v)] = std::max(f[Eigen::Index(v)], out.iso + 1e-9 * (1 + std::abs(out.iso)));
  return out;
}

// Stage 6 with the surface mesher; criteria in multiples of `spacing`.
SurfaceMesh mesh_level_set(const TetComplex& complex, const ImplicitFunction& implicit, const std::vector<Point3>& seeds,
                           const ContouringOptions& options, double spacing, Progress& progress) {
  Index deepest = 0;
  for (Index v = 0; v < Index(complex.vertex_count()); ++v)
    if (implicit.f[v] < implicit.f[deepest]) deepest = v;
  const Point3 inside = complex.positions[deepest];
  // The level set lies in the refined box around 0 (diagonal 1, plus margins).
  const double bounding_radius = norm(inside) + 0.5 + std::sqrt(3.0) * kRefinementMargin;
  SurfaceMesherCriteria criteria{options.angle_degrees, options.radius * spacing, options.distance * spacing};
  criteria.fitting_iterations = options.vertex_fitting;
  // About 200 evaluations per output vertex are typical; a level set that
  // needs far more vertices than there are points is noise, not surface.
  // Under 200 points the allowance is 100 vertices a point, at least 2,000:
  // a flat 20,000 let 10 to 20 points run the mesher 1.9 s before it gave up
  // for marching tetrahedra (now 0.2 s, the same surfaces).
  const std::uint64_t points = complex.point_count;
  criteria.max_evaluations = 200 * std::max<std::uint64_t>(std::clamp<std::uint64_t>(100 * points, 2'000, 20'000), 10 * points);
  return delaunay_surface_mesh(complex, implicit.f, implicit.iso, inside, bounding_radius, seeds, criteria, progress);
}

// Unit normals of the input points: the gradient of f, averaged at the
// vertices and interpolated to points that are not vertices.
std::vector<Vector3> oriented_normals(const TetComplex& complex, const Eigen::VectorXd& f,
                                      const std::vector<Barycentric>& located, std::size_t point_count) {
  std::vector<Vector3> gradients = vertex_gradients(complex, f, located.empty() ? point_count : complex.vertex_count());
  std::vector<Vector3> normals(point_count);
  for (std::size_t i = 0; i < point_count; ++i) {
    // Subsampled: gradients has one entry per complex vertex, fewer than the
    // points (reading gradients[i] first overran it).
    Vector3 g{0, 0, 0};
    if (located.empty()) g = gradients[i];
    else
      for (int k = 0; k < 4; ++k) g = add(g, scale(gradients[located[i].vertices[k]], located[i].weights[k]));
    normals[i] = normalized(g, {0, 0, 1});
  }
  return normals;
}

}  // namespace

void check_points(const PointSet& points, const ReconstructOptions& options) { checked_distinct_points(points, options); }

Reconstruction reconstruct(const PointSet& input, const ReconstructOptions& options, Progress& progress) {
  // One BLAS thread: as fast here on two cores, no spinning threads beside a
  // concurrent job's, and the same sums (so the same surface) on every run.
  set_blas_threads(1);
  DistinctPoints distinct = checked_distinct_points(input, options);
  const UnitFrame frame(distinct.positions);
  std::vector<Point3> points;
  points.reserve(distinct.positions.size());
  for (const auto& p : distinct.positions) points.push_back(frame.to_unit(p));
  const std::size_t n = points.size();

  Reconstruction r;
  r.distinct_points = n;

  // 0. Denoising: the data term pins f to the points and the complex is built
  // on them, so noise of the order of their spacing must go first.
  if (options.denoise.mode != Denoising::off) {
    progress.report("denoising", 0.0, {{"points", double(n)}});
    r.noise_level = noise_level(points, average_spacing(points));
    r.denoised = options.denoise.mode == Denoising::on || r.noise_level > options.denoise.noisy_level;
    if (r.denoised) points = distinct_or_original(smooth_by_local_jets(points, options.denoise.scales), points);
    progress.check_cancelled();
  }
  const double spacing = average_spacing(points);
  r.average_spacing = spacing * frame.diagonal;

  // Large inputs: the function lives on a representative subset of the points;
  // every point still enters the data term, the iso-value and the normals.
  const std::vector<Index> representatives = representative_subset(points, options.max_solve_points, spacing);
  const bool subsampled = representatives.size() < n;
  std::vector<Point3> solve_points;
  solve_points.reserve(representatives.size());
  for (Index i : representatives) solve_points.push_back(points[i]);
  const std::size_t m = solve_points.size();
  r.solve_points = m;
  // The function cannot resolve finer than its own vertices: the surface
  // mesher's criteria follow their spacing, not the input's.
  const double solve_spacing = subsampled ? average_spacing(solve_points) : spacing;

  // 1. Delaunay tetrahedralization.
  progress.report("delaunay", 0.02, {{"points", double(n)}, {"solve_points", double(m)}, {"noise_level", r.noise_level}});
  TetComplex complex = delaunay_with_bounding_sphere(solve_points, {0, 0, 0}, kSphereRadius, kSpherePoints);
  r.sphere_points = complex.sphere_count;
  progress.check_cancelled();

  // 2. Voronoi-PCA tensors (or the file's normals).
  PointTensors tensors;
  if (options.use_input_normals) {
    std::vector<Vector3> normals;
    for (Index i : representatives) normals.push_back(input.normals[distinct.first_input[i]]);
    tensors = tensors_from_normals(normals);
  } else {
    progress.report("covariances", 0.05, {{"tetrahedra", double(complex.tets.size())}});
    std::vector<CellMoments> cells = voronoi_cell_moments(complex, m);
    ProgressRange tensor_progress(progress, 0.05, 0.2);
    tensors = voronoi_pca_tensors(solve_points, cells, options.tensors, tensor_progress);
  }
  r.mean_anisotropy = std::accumulate(tensors.anisotropy.begin(), tensors.anisotropy.end(), 0.0) / double(m);

  // 3. Delaunay refinement.
  RefinementOptions refinement;
  refinement.radius_edge_bound = options.radius_edge_bound;
  refinement.max_steiner_ratio = options.max_steiner_ratio;
  refinement.min_budgeted_points = kMinBudgetedPoints;
  for (int k = 0; k < 3; ++k) {
    refinement.box_min[k] = frame.lo_unit[k] - kRefinementMargin;
    refinement.box_max[k] = frame.hi_unit[k] + kRefinementMargin;
  }
  ProgressRange refinement_progress(progress, 0.2, 0.35);
  complex = refine(complex, refinement, refinement_progress);
  r.steiner_points = complex.steiner_count();
  r.tetrahedra = complex.tets.size();

  // 4 and 5. Assembly and eigen-solve.
  const std::vector<Barycentric> located = subsampled ? locate(complex, points) : std::vector<Barycentric>{};
  const ImplicitFunction implicit = solve_implicit_function(complex, tensors, located, n, options.energy, progress, r);

  // 6. Contouring, and the points' oriented normals.
  progress.report("contouring", 0.85);
  r.surface = marching_tetrahedra(complex, implicit.f, implicit.iso);
  r.contouring = Contouring::marching_tetrahedra;
  if (options.contouring.method == Contouring::surface_mesher && solve_spacing > 0) {
    ProgressRange mesher_progress(progress, 0.85, 0.98);
    // A few seeds per component keep the output as coarse as the criteria
    // allow (seeds become vertices); on a convoluted component they can span no
    // facet of the level set (a noisy knot, scratch), and more are needed.
    SurfaceMesh meshed;
    std::size_t seed_count = 0;
    for (std::size_t seeds_per_component : {16, 256}) {
      const std::vector<Point3> seeds = level_set_seeds(r.surface, seeds_per_component);
      if (seeds.size() == seed_count) break;  // small components: no more seeds to try
      seed_count = seeds.size();
      meshed = mesh_level_set(complex, implicit, seeds, options.contouring, solve_spacing, mesher_progress);
      if (meshed.failure != MesherFailure::no_facets) break;
    }
    if (meshed.mesh) {
      r.surface = std::move(*meshed.mesh);
      r.contouring = Contouring::surface_mesher;
    }
  }
  r.dropped_components = drop_unsupported_components(r.surface, points, kSupportReach * solve_spacing);
  for (auto& p : r.surface.positions) p = frame.from_unit(p);

  r.oriented_points.positions = distinct.positions;
  r.oriented_points.normals = oriented_normals(complex, implicit.f, located, n);
  progress.report("contouring", 1.0, {{"vertices", double(r.surface.positions.size())}, {"faces", double(r.surface.triangles.size())}});
  return r;
}

}  // namespace varimesh::reconstruct
