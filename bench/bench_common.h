#pragma once
// Shared pieces of the benchmark programs: run a measurement in a child
// process (for its own peak memory), read models, print tables.
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "mesh/types.h"

namespace varimesh::bench {

// Figures a measurement reports, by name.
using Row = std::map<std::string, double>;

// Runs `measure` in a forked child and returns its figures plus "peak_mib",
// the child's peak resident memory. On a crash returns {"failed": 1}.
Row in_child(const std::function<Row()>& measure);

double seconds_since(double start);
double now();

TriangleMesh read_triangle_mesh(const std::string& path);

// Midpoint subdivision (each triangle into four), to build large inputs.
TriangleMesh subdivide(const TriangleMesh& mesh);

void print_table(const std::vector<std::string>& columns, const std::vector<std::vector<std::string>>& rows);
std::string fixed(double value, int decimals);

// "a,b,c" -> {"a", "b", "c"}: the benchmarks' list arguments.
std::vector<std::string> split_list(const std::string& list);

// A model or point-set argument: a path when it names a directory, else a file
// of ../shared/data/<folder> ("meshes", "points").
std::string shared_data_file(const std::string& name, const std::string& folder);

}  // namespace varimesh::bench
