#include "mesh/validate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "common/error.h"
#include "mesh/mesh_topology.h"

namespace varimesh {
namespace {

using topology::EdgeKind;
using topology::EdgeTable;

std::string str(std::size_t n) { return std::to_string(n); }

std::string edge_name(const EdgeTable& table, std::size_t e) {
  const auto [low, high] = table.ends(e);
  return "edge (" + str(std::size_t(low)) + ", " + str(std::size_t(high)) + ")";
}

// Keeps the first `max` findings of one code, in element order.
class FindingList {
 public:
  FindingList(std::string code, std::string kind, std::size_t max)
      : code_(std::move(code)), kind_(std::move(kind)), max_(max) {}

  bool wants_more() const { return findings_.size() < max_; }
  void add(Index element, std::string message) {
    if (wants_more()) findings_.push_back({code_, kind_, element, std::move(message)});
  }
  void append_to(std::vector<Finding>& out) const {
    out.insert(out.end(), findings_.begin(), findings_.end());
  }

 private:
  std::string code_, kind_;
  std::size_t max_;
  std::vector<Finding> findings_;
};

// The vertex used most often by a face, and how often (1 when none repeats).
std::pair<Index, std::size_t> most_repeated_vertex(const PolygonMesh& mesh, std::size_t f,
                                                   std::vector<Index>& scratch) {
  scratch.assign(mesh.face(f), mesh.face(f) + mesh.degree(f));
  std::sort(scratch.begin(), scratch.end());
  std::pair<Index, std::size_t> best{-1, 1};
  for (std::size_t i = 0, j = 0; i < scratch.size(); i = j) {
    while (j < scratch.size() && scratch[j] == scratch[i]) ++j;
    if (j - i > best.second) best = {scratch[i], j - i};
  }
  return best;
}

// Half the norm of the summed cross products of the fan triangles: exact for
// planar polygons, and zero exactly when the cross products cancel or vanish.
double polygon_area(const PolygonMesh& mesh, std::size_t f) {
  using namespace topology;
  const Index* v = mesh.face(f);
  const Point3& p0 = mesh.positions[v[0]];
  Vector3 sum{0, 0, 0};
  for (std::size_t i = 1; i + 1 < mesh.degree(f); ++i) {
    const Vector3 n = cross(sub(mesh.positions[v[i]], p0), sub(mesh.positions[v[i + 1]], p0));
    for (int k = 0; k < 3; ++k) sum[k] += n[k];
  }
  return 0.5 * norm(sum);
}

std::string times(std::size_t n) { return n == 2 ? "twice" : str(n) + " times"; }

std::string area_message(std::size_t f, std::size_t degree, double area) {
  const std::string face = "face " + str(f);
  if (degree < 3) return face + " has only " + str(degree) + " vertices";
  if (area == 0) return face + " has zero area";
  char text[64];
  std::snprintf(text, sizeof text, "%.3g", area);
  return face + " has area " + text + ", below 1e-14 times the squared bounding-box diagonal";
}

void check_faces(const PolygonMesh& mesh, const std::vector<bool>& used, ValidationReport& report,
                 FindingList& repeated, FindingList& zero_area) {
  const double min_area = 1e-14 * topology::bounding_box(mesh.positions, used).squared_diagonal();
  std::vector<Index> scratch;
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    const auto [vertex, count] = most_repeated_vertex(mesh, f, scratch);
    if (count > 1) {
      ++report.repeated_vertex_faces;
      repeated.add(Index(f), "face " + str(f) + " uses vertex " + str(std::size_t(vertex)) + " " +
                                 times(count));
    }
    const double area = mesh.degree(f) < 3 ? 0.0 : polygon_area(mesh, f);
    if (area == 0 || area < min_area) {
      ++report.zero_area_faces;
      zero_area.add(Index(f), area_message(f, mesh.degree(f), area));
    }
  }
}

// Edges are listed by their first face, as Finding::element says.
std::vector<std::size_t> edges_of_kind(const EdgeTable& table, EdgeKind kind) {
  std::vector<std::size_t> edges;
  for (std::size_t e = 0; e < table.edge_count(); ++e)
    if (topology::edge_kind(table, e) == kind) edges.push_back(e);
  std::stable_sort(edges.begin(), edges.end(), [&](std::size_t a, std::size_t b) {
    return table.use(a, 0).face < table.use(b, 0).face;
  });
  return edges;
}

std::string face_list(const EdgeTable& table, std::size_t e) {
  constexpr std::size_t kListed = 10;
  std::string list;
  for (std::size_t i = 0; i < std::min(table.use_count(e), kListed); ++i)
    list += (i ? ", " : "") + str(std::size_t(table.use(e, i).face));
  return table.use_count(e) > kListed ? list + ", ..." : list;
}

void check_edges(const EdgeTable& table, ValidationReport& report, FindingList& non_manifold,
                 FindingList& orientation) {
  const auto crowded = edges_of_kind(table, EdgeKind::non_manifold);
  report.non_manifold_edges = crowded.size();
  for (std::size_t e : crowded) {
    if (!non_manifold.wants_more()) break;
    non_manifold.add(table.use(e, 0).face, edge_name(table, e) + " is shared by " +
                                               str(table.use_count(e)) + " faces (faces " +
                                               face_list(table, e) + ")");
  }
  const auto flipped = edges_of_kind(table, EdgeKind::flipped);
  report.orientation_conflicts = flipped.size();
  for (std::size_t e : flipped) {
    if (!orientation.wants_more()) break;
    orientation.add(table.use(e, 0).face, "faces " + str(std::size_t(table.use(e, 0).face)) +
                                              " and " + str(std::size_t(table.use(e, 1).face)) +
                                              " disagree on orientation along " +
                                              edge_name(table, e));
  }
}

void check_vertices(const PolygonMesh& mesh, const EdgeTable& table, const std::vector<bool>& used,
                    ValidationReport& report, FindingList& split, FindingList& unused) {
  NullProgress no_progress;
  CancelPoller poller(no_progress);
  const auto split_vertices = topology::split_vertices(mesh, table, poller);
  report.non_manifold_vertices = split_vertices.size();
  for (const auto& s : split_vertices) {
    if (!split.wants_more()) break;
    split.add(s.vertex, "vertex " + str(std::size_t(s.vertex)) + " joins " +
                            str(std::size_t(s.fans)) + " separate fans of faces");
  }
  if (mesh.face_count() == 0) return;  // a point set: its points are the data
  for (std::size_t v = 0; v < used.size(); ++v) {
    if (used[v]) continue;
    ++report.unused_vertices;
    unused.add(Index(v), "vertex " + str(v) + " is used by no face");
  }
}

[[noreturn]] void throw_first(const ValidationReport& report, const std::vector<std::string>& codes,
                              const std::string& error_code, const std::string& summary) {
  for (const auto& finding : report.findings)
    if (std::find(codes.begin(), codes.end(), finding.code) != codes.end())
      throw InputError(error_code, finding.message,
                       topology::at_element(finding.element, finding.element_kind));
  throw InputError(error_code, summary);  // the findings were not kept (max_findings = 0)
}

}  // namespace

ValidationReport validate(const PolygonMesh& mesh, std::size_t max_findings) {
  topology::check_indices(mesh);
  NullProgress no_progress;
  CancelPoller poller(no_progress);
  ValidationReport report;
  FindingList repeated("repeated_vertex", "face", max_findings);
  FindingList zero_area("zero_area_face", "face", max_findings);
  FindingList non_manifold_edge("non_manifold_edge", "edge", max_findings);
  FindingList non_manifold_vertex("non_manifold_vertex", "vertex", max_findings);
  FindingList orientation("inconsistent_orientation", "edge", max_findings);
  FindingList unused("unused_vertex", "vertex", max_findings);

  const auto used = topology::used_vertices(mesh);
  check_faces(mesh, used, report, repeated, zero_area);
  const auto table = topology::build_edge_table(mesh, poller);
  check_edges(table, report, non_manifold_edge, orientation);
  check_vertices(mesh, table, used, report, non_manifold_vertex, unused);

  for (const FindingList* list :
       {&repeated, &zero_area, &non_manifold_edge, &non_manifold_vertex, &orientation, &unused})
    list->append_to(report.findings);
  return report;
}

void require_no_degenerate_faces(const ValidationReport& report) {
  const std::size_t count = report.repeated_vertex_faces + report.zero_area_faces;
  if (count == 0) return;
  throw_first(report, {"repeated_vertex", "zero_area_face"}, "degenerate_face",
              "the mesh has " + str(count) + " degenerate faces");
}

void require_manifold(const ValidationReport& report) {
  if (report.non_manifold_edges + report.non_manifold_vertices == 0) return;
  throw_first(report, {"non_manifold_edge", "non_manifold_vertex"}, "non_manifold",
              "the mesh has " + str(report.non_manifold_edges) + " non-manifold edges and " +
                  str(report.non_manifold_vertices) + " non-manifold vertices");
}

void require_oriented(const ValidationReport& report) {
  if (report.orientation_conflicts == 0) return;
  throw_first(report, {"inconsistent_orientation"}, "inconsistent_orientation",
              "the mesh has " + str(report.orientation_conflicts) +
                  " edges used twice in the same direction");
}

void require_coordinates_in_range(const std::vector<Point3>& positions) {
  for (std::size_t v = 0; v < positions.size(); ++v)
    for (double c : positions[v])
      if (!(std::abs(c) <= kMaxCoordinate)) {
        char value[32];
        std::snprintf(value, sizeof value, "%g", c);
        throw InputError("coordinate_out_of_range",
                         "vertex " + str(v) + " has coordinate " + value +
                             ", beyond the supported ±1e30 (areas and volumes of such values overflow)",
                         at_element("vertex", std::int64_t(v)));
      }
}

// Outgoing edges bucketed by vertex and sorted by target: O(E log valence),
// without the sort of all edges that validate() does (a tenth of the
// approximate job's instructions on the 446-face joint).
bool is_closed_manifold(const PolygonMesh& m) {
  const std::size_t n = m.positions.size();
  if (m.face_count() == 0) return false;
  std::vector<Index> start(n + 1, 0);
  for (Index v : m.face_vertices) ++start[std::size_t(v) + 1];
  for (std::size_t v = 0; v < n; ++v) start[v + 1] += start[v];
  struct Outgoing {
    Index to, previous;  // the edge v -> to of a face, and that face's vertex before v
  };
  std::vector<Outgoing> out(m.face_vertices.size());
  std::vector<Index> fill(start.begin(), start.end() - 1);
  for (std::size_t f = 0; f < m.face_count(); ++f)
    for (std::size_t i = 0, d = m.degree(f); i < d; ++i) {
      const Index v = m.face(f)[i];
      out[std::size_t(fill[v]++)] = {m.face(f)[(i + 1) % d], m.face(f)[(i + d - 1) % d]};
    }
  for (std::size_t v = 0; v < n; ++v)
    std::sort(out.begin() + start[v], out.begin() + start[v + 1], [](const Outgoing& a, const Outgoing& b) { return a.to < b.to; });
  auto find = [&](Index from, Index to) -> const Outgoing* {
    auto first = out.begin() + start[from], last = out.begin() + start[from + 1];
    auto it = std::lower_bound(first, last, to, [](const Outgoing& e, Index key) { return e.to < key; });
    return it != last && it->to == to ? &*it : nullptr;
  };
  for (std::size_t v = 0; v < n; ++v) {
    const Index first = start[v], last = start[v + 1];
    for (Index k = first; k < last; ++k) {
      const Index to = out[std::size_t(k)].to;
      if (to == Index(v) || (k > first && out[std::size_t(k - 1)].to == to)) return false;  // a loop, or an edge twice
      if (!find(to, Index(v))) return false;  // a border edge, or a flipped face
    }
    if (first == last) continue;
    // From the first outgoing edge, the face before each one shares the edge
    // (v, previous): one fan must visit them all.
    Index steps = 0;
    const Outgoing* e = &out[std::size_t(first)];
    do {
      e = find(Index(v), e->previous);
      ++steps;
    } while (e && e != &out[std::size_t(first)] && steps <= last - first);
    if (steps != last - first) return false;
  }
  return true;
}

}  // namespace varimesh
