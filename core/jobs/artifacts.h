#pragma once
// Storing geometry as job artifacts and rendering them to download formats.
#include "jobs/registry.h"
#include "mesh/io.h"

namespace varimesh::jobs {

// Lossless storage: binary PLY for surfaces and point sets, medit for volumes.
Artifact store_geometry(std::string name, const Geometry& geometry);
// The same for a surface mesh or point set (a PolygonMesh without faces).
Artifact store_geometry(std::string name, PolygonMesh surface);
Geometry load_geometry(const Artifact& artifact);

std::string geometry_kind(const Geometry& geometry);  // "points", "surface", "volume"
std::vector<std::string> formats_for(const std::string& geometry_kind);
std::string render(const Artifact& artifact, const std::string& format, const RenderOptions& options);

// Parses job input bytes; `format` is "" (sniff) or a format name.
Geometry read_input(std::string_view bytes, const std::string& format = "");

}  // namespace varimesh::jobs
