#include "bench_common.h"

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unordered_map>

#include "mesh/convert.h"
#include "mesh/io.h"

namespace varimesh::bench {

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
double seconds_since(double start) { return now() - start; }

Row in_child(const std::function<Row()>& measure) {
  int fds[2];
  if (pipe(fds) != 0) return {{"failed", 1}};
  std::fflush(stdout);
  pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    Row row;
    try {
      row = measure();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "measurement failed: %s\n", e.what());
      row = {{"failed", 1}};
    }
    std::ostringstream out;
    out.precision(17);
    for (const auto& [k, v] : row) out << k << " " << v << "\n";
    std::string text = out.str();
    if (write(fds[1], text.data(), text.size()) < 0) _exit(2);
    _exit(0);
  }
  close(fds[1]);
  std::string text;
  char buffer[4096];
  for (ssize_t n; (n = read(fds[0], buffer, sizeof buffer)) > 0;) text.append(buffer, std::size_t(n));
  close(fds[0]);
  int status = 0;
  rusage usage{};
  wait4(pid, &status, 0, &usage);
  Row row;
  std::istringstream in(text);
  std::string key;
  double value;
  while (in >> key >> value) row[key] = value;
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0 || row.empty()) row = {{"failed", 1}};
  row["peak_mib"] = double(usage.ru_maxrss) / 1024.0;
  return row;
}

TriangleMesh read_triangle_mesh(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::stringstream s;
  s << in.rdbuf();
  return triangulate(read_geometry(s.str()).surface);
}

TriangleMesh subdivide(const TriangleMesh& mesh) {
  TriangleMesh out;
  out.positions = mesh.positions;
  std::unordered_map<std::uint64_t, Index> midpoint;
  auto mid = [&](Index a, Index b) {
    std::uint64_t key = (std::uint64_t(std::min(a, b)) << 32) | std::uint64_t(std::max(a, b));
    auto [it, inserted] = midpoint.try_emplace(key, Index(out.positions.size()));
    if (inserted) {
      const Point3 &p = out.positions[a], &q = out.positions[b];
      out.positions.push_back({(p[0] + q[0]) / 2, (p[1] + q[1]) / 2, (p[2] + q[2]) / 2});
    }
    return it->second;
  };
  for (const auto& t : mesh.triangles) {
    Index ab = mid(t[0], t[1]), bc = mid(t[1], t[2]), ca = mid(t[2], t[0]);
    out.triangles.push_back({t[0], ab, ca});
    out.triangles.push_back({ab, t[1], bc});
    out.triangles.push_back({ca, bc, t[2]});
    out.triangles.push_back({ab, bc, ca});
  }
  return out;
}

std::string fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, value);
  return buffer;
}

void print_table(const std::vector<std::string>& columns, const std::vector<std::vector<std::string>>& rows) {
  std::vector<std::size_t> width(columns.size());
  for (std::size_t c = 0; c < columns.size(); ++c) {
    width[c] = columns[c].size();
    for (const auto& r : rows) width[c] = std::max(width[c], r[c].size());
  }
  auto line = [&](const std::vector<std::string>& cells) {
    std::printf("|");
    for (std::size_t c = 0; c < cells.size(); ++c) std::printf(" %*s |", int(width[c]), cells[c].c_str());
    std::printf("\n");
  };
  line(columns);
  std::printf("|");
  for (auto w : width) std::printf("%s|", std::string(w + 2, '-').c_str());
  std::printf("\n");
  for (const auto& r : rows) line(r);
  std::fflush(stdout);
}

std::vector<std::string> split_list(const std::string& list) {
  std::vector<std::string> out;
  std::stringstream stream(list);
  for (std::string item; std::getline(stream, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

std::string shared_data_file(const std::string& name, const std::string& folder) {
  if (std::filesystem::path(name).has_parent_path()) return name;
  return std::string(VARIMESH_SHARED_DATA) + "/" + folder + "/" + name;
}

}  // namespace varimesh::bench
