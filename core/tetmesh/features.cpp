#include "tetmesh/features.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <unordered_map>

#include "common/error.h"
#include "mesh/edge_chains.h"
#include "mesh/vector_math.h"

namespace varimesh::tetmesh {
namespace {

std::uint64_t edge_key(Index a, Index b) {
  if (a > b) std::swap(a, b);
  return (std::uint64_t(std::uint32_t(a)) << 32) | std::uint32_t(b);
}

Vector3 face_normal(const TriangleMesh& mesh, std::size_t f) {
  const auto& t = mesh.triangles[f];
  const auto& p = mesh.positions;
  return normalized(cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]])), {0, 0, 0});
}

// Every edge of the mesh once, as (low, high), with a face on each side.
struct EdgeFaces {
  std::array<Index, 2> ends;
  Index face, other;  // other: -1 on a border
};

std::vector<EdgeFaces> mesh_edges(const TriangleMesh& mesh, const TriangleAdjacency& adjacency) {
  std::vector<EdgeFaces> edges;
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (int i = 0; i < 3; ++i) {
      Index a = mesh.triangles[f][i], b = mesh.triangles[f][(i + 1) % 3], g = adjacency.neighbor[f][i];
      if (g >= 0 && g < Index(f)) continue;  // listed from the other face
      edges.push_back({{std::min(a, b), std::max(a, b)}, Index(f), g});
    }
  return edges;
}

// Unmarks the chains of sharp edges (joined through vertices with exactly
// two) shorter than `min_length` that end in a dart. A short chain between
// two corners (a CAD part's small face) stays.
void drop_short_chains(const TriangleMesh& mesh, const std::vector<EdgeFaces>& edges, double min_length,
                       std::vector<char>& sharp) {
  std::vector<std::size_t> sharp_index;  // into edges
  std::vector<std::array<Index, 2>> ends;
  for (std::size_t e = 0; e < edges.size(); ++e)
    if (sharp[e]) sharp_index.push_back(e), ends.push_back(edges[e].ends);
  const EdgeChains chains = edge_chains(ends, mesh.positions.size());
  std::vector<double> length(ends.size(), 0.0);
  std::vector<char> loose_end(ends.size(), 0);  // the chain ends in a dart (a vertex with one sharp edge)
  for (std::size_t i = 0; i < ends.size(); ++i) {
    length[chains.chain[i]] += norm(sub(mesh.positions[ends[i][1]], mesh.positions[ends[i][0]]));
    for (Index v : ends[i]) loose_end[chains.chain[i]] |= chains.degree[v] == 1;
  }
  for (std::size_t i = 0; i < ends.size(); ++i) {
    const Index c = chains.chain[i];
    if (edges[sharp_index[i]].other >= 0 && loose_end[c] && length[c] < min_length) sharp[sharp_index[i]] = 0;
  }
}

}  // namespace

// Relative to a vertex of the mesh: about the coordinate origin, a model far
// from it (a unit cube at 1e6, as in UTM coordinates) cancelled to nonsense.
double signed_enclosed_volume(const TriangleMesh& mesh) {
  if (mesh.triangles.empty()) return 0;
  const Point3 origin = mesh.positions[mesh.triangles[0][0]];  // a used one
  double six_volume = 0;
  for (const auto& t : mesh.triangles)
    six_volume += dot(sub(mesh.positions[t[0]], origin), cross(sub(mesh.positions[t[1]], origin), sub(mesh.positions[t[2]], origin)));
  return six_volume / 6;
}

double interior_dihedral_degrees(const TriangleMesh& mesh, Index f, Index g, Index a, Index b, bool outward) {
  const Vector3 nf = face_normal(mesh, std::size_t(f)), ng = face_normal(mesh, std::size_t(g));
  const double turn = std::acos(std::clamp(dot(nf, ng), -1.0, 1.0)) * 180 / M_PI;
  Index d = -1;  // g's corner off the edge
  for (Index v : mesh.triangles[g])
    if (v != a && v != b) d = v;
  const bool concave = d >= 0 && (dot(nf, sub(mesh.positions[d], mesh.positions[a])) > 0) == outward;
  return concave ? 180 + turn : 180 - turn;
}

Features detect_features(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FeatureOptions& options) {
  const std::size_t n = mesh.positions.size();
  Features out;
  std::vector<EdgeFaces> edges = mesh_edges(mesh, adjacency);
  std::unordered_map<std::uint64_t, std::size_t> edge_index;
  edge_index.reserve(edges.size() * 2);
  for (std::size_t e = 0; e < edges.size(); ++e) edge_index[edge_key(edges[e].ends[0], edges[e].ends[1])] = e;

  // Sharp edges.
  std::vector<char> sharp(edges.size(), 0);
  if (!options.sharp_edges.empty()) {
    for (std::size_t i = 0; i < options.sharp_edges.size(); ++i) {
      auto [a, b] = options.sharp_edges[i];
      auto it = a >= 0 && b >= 0 && std::size_t(a) < n && std::size_t(b) < n ? edge_index.find(edge_key(a, b)) : edge_index.end();
      if (it == edge_index.end())
        throw InputError("invalid_parameter",
                         "sharp edge " + std::to_string(i) + " (" + std::to_string(a) + ", " + std::to_string(b) +
                             ") is not an edge of the mesh",
                         at_field("params.sharp_edges[" + std::to_string(i) + "]"));
      sharp[it->second] = 1;
    }
  } else {
    const double threshold = std::cos(options.sharp_angle_degrees * M_PI / 180.0);
    for (std::size_t e = 0; e < edges.size(); ++e)
      sharp[e] = edges[e].other < 0 || dot(face_normal(mesh, std::size_t(edges[e].face)), face_normal(mesh, std::size_t(edges[e].other))) < threshold;
  }
  if (options.sharp_edges.empty() && options.min_crease_length.value_or(0) > 0)
    drop_short_chains(mesh, edges, *options.min_crease_length, sharp);

  // Vertex kinds from the number of sharp edges at each vertex.
  std::vector<int> sharp_degree(n, 0);
  for (std::size_t e = 0; e < edges.size(); ++e)
    if (sharp[e]) ++sharp_degree[edges[e].ends[0]], ++sharp_degree[edges[e].ends[1]];
  out.vertex_kind.assign(n, VertexKind::smooth);
  for (std::size_t v = 0; v < n; ++v)
    out.vertex_kind[v] = sharp_degree[v] == 0 ? VertexKind::smooth : sharp_degree[v] == 1 ? VertexKind::dart
                         : sharp_degree[v] == 2 ? VertexKind::crease : VertexKind::corner;
  for (std::size_t i = 0; i < options.tip_vertices.size(); ++i) {
    Index v = options.tip_vertices[i];
    if (v < 0 || std::size_t(v) >= n)
      throw InputError("invalid_parameter", "tip vertex " + std::to_string(v) + " is not a vertex of the mesh",
                       at_field("params.tip_vertices[" + std::to_string(i) + "]"));
    if (sharp_degree[v] == 0) out.vertex_kind[v] = VertexKind::tip;
    else if (sharp_degree[v] == 2) out.vertex_kind[v] = VertexKind::cusp;
  }
  auto is_feature = [&](Index v) {
    VertexKind k = out.vertex_kind[v];
    return k == VertexKind::dart || k == VertexKind::corner || k == VertexKind::tip || k == VertexKind::cusp;
  };
  for (std::size_t v = 0; v < n; ++v)
    if (is_feature(Index(v))) out.feature_vertices.push_back(Index(v));

  // Creases: walk the sharp edges from each feature vertex, then the cycles left.
  std::vector<std::vector<Index>> sharp_at(n);  // sharp edge indices (into out.sharp_edges) at each vertex
  std::vector<std::size_t> sharp_edge_source;  // index into edges of each sharp edge
  for (std::size_t e = 0; e < edges.size(); ++e)
    if (sharp[e]) {
      Index id = Index(out.sharp_edges.size());
      out.sharp_edges.push_back(edges[e].ends);
      sharp_edge_source.push_back(e);
      sharp_at[edges[e].ends[0]].push_back(id);
      sharp_at[edges[e].ends[1]].push_back(id);
    }
  out.sharp_edge_crease.assign(out.sharp_edges.size(), -1);
  auto walk = [&](Index start, Index first_edge) {
    Crease crease;
    crease.vertices.push_back(start);
    Index v = start, e = first_edge;
    const Index id = Index(out.creases.size());
    while (true) {
      out.sharp_edge_crease[e] = id;
      v = out.sharp_edges[e][0] == v ? out.sharp_edges[e][1] : out.sharp_edges[e][0];
      if (v == start) {
        // A loop through a feature vertex (a cusp) is an open crease from it to itself.
        crease.cyclic = !is_feature(start);
        if (!crease.cyclic) crease.vertices.push_back(v);
        break;
      }
      crease.vertices.push_back(v);
      if (is_feature(v)) break;
      Index next = -1;
      for (Index f : sharp_at[v])
        if (out.sharp_edge_crease[f] < 0) next = f;
      if (next < 0) break;
      e = next;
    }
    out.creases.push_back(std::move(crease));
  };
  for (Index v : out.feature_vertices)
    for (Index e : sharp_at[v])
      if (out.sharp_edge_crease[e] < 0) walk(v, e);
  for (std::size_t e = 0; e < out.sharp_edges.size(); ++e)
    if (out.sharp_edge_crease[e] < 0) walk(out.sharp_edges[e][0], Index(e));
  out.crease_angle.assign(out.creases.size(), 360.0);
  const bool outward = faces_outward(mesh);
  for (std::size_t e = 0; e < out.sharp_edges.size(); ++e) {
    const EdgeFaces& faces = edges[sharp_edge_source[e]];
    if (faces.other < 0) continue;  // a border: no angle
    double& angle = out.crease_angle[out.sharp_edge_crease[e]];
    angle = std::min(angle, interior_dihedral_degrees(mesh, faces.face, faces.other, faces.ends[0], faces.ends[1], outward));
  }

  // Patches: faces connected across edges that are not sharp.
  out.face_patch.assign(mesh.triangles.size(), -1);
  std::vector<Index> stack;
  for (std::size_t seed = 0; seed < mesh.triangles.size(); ++seed) {
    if (out.face_patch[seed] >= 0) continue;
    const Index patch = Index(out.patch_count++);
    out.face_patch[seed] = patch;
    stack.assign(1, Index(seed));
    while (!stack.empty()) {
      Index f = stack.back();
      stack.pop_back();
      for (int i = 0; i < 3; ++i) {
        Index g = adjacency.neighbor[f][i];
        if (g < 0 || out.face_patch[g] >= 0) continue;
        Index a = mesh.triangles[f][i], b = mesh.triangles[f][(i + 1) % 3];
        if (sharp[edge_index.at(edge_key(a, b))]) continue;
        out.face_patch[g] = patch;
        stack.push_back(g);
      }
    }
  }
  return out;
}

}  // namespace varimesh::tetmesh
