#include "jobs/artifacts.h"

#include "common/error.h"

namespace varimesh::jobs {

std::string geometry_kind(const Geometry& geometry) {
  if (geometry.is_volume()) return "volume";
  return geometry.is_point_set() ? "points" : "surface";
}

Artifact store_geometry(std::string name, const Geometry& geometry) {
  Artifact artifact;
  artifact.name = std::move(name);
  artifact.geometry = geometry_kind(geometry);
  Format storage = geometry.is_volume() ? Format::Medit : Format::Ply;
  artifact.storage_format = std::string(format_name(storage));
  artifact.bytes = write_geometry(geometry, storage);
  for (std::size_t f = 0; f < geometry.surface.face_count() && !artifact.polygons; ++f)
    artifact.polygons = geometry.surface.degree(f) > 3;
  return artifact;
}

Artifact store_geometry(std::string name, PolygonMesh surface) {
  Geometry g;
  g.surface = std::move(surface);
  return store_geometry(std::move(name), g);
}

Geometry load_geometry(const Artifact& artifact) {
  auto format = format_from_name(artifact.storage_format);
  if (!format) throw std::runtime_error("unknown storage format " + artifact.storage_format);
  return read_geometry(artifact.bytes, *format);
}

std::vector<std::string> formats_for(const std::string& geometry_kind) {
  if (geometry_kind == "points") return {"drc", "ply", "xyz", "pwn", "obj", "off"};
  if (geometry_kind == "volume") return {"mesh", "vtu", "msh", "drc", "ply", "obj", "off", "stl"};
  if (geometry_kind == "parameterization") return {"obj"};  // a mesh with texture coordinates, stored as OBJ text
  return {"drc", "ply", "obj", "off", "stl", "xyz", "pwn"};
}

std::string render(const Artifact& artifact, const std::string& format, const RenderOptions& options) {
  auto target = format_from_name(format);
  if (!target) throw InputError("format_unsupported", "unknown format '" + format + "'", at_field("format"));
  if (artifact.storage_format == format) return artifact.bytes;
  auto allowed = formats_for(artifact.geometry);
  if (std::find(allowed.begin(), allowed.end(), format) == allowed.end()) {
    std::string list;
    for (const auto& f : allowed) list += (list.empty() ? "" : ", ") + f;
    throw InputError("format_unsupported",
                     "format '" + format + "' cannot hold " + artifact.geometry + " (use one of: " + list + ")",
                     at_field("format"));
  }
  WriteOptions write_options;
  write_options.position_quantization = options.position_quantization;
  write_options.compression_level = options.compression_level;
  write_options.normal_quantization = options.normal_quantization;
  return write_geometry(load_geometry(artifact), *target, write_options);
}

Geometry read_input(std::string_view bytes, const std::string& format) {
  Format f = Format::Auto;
  if (!format.empty()) {
    auto named = format_from_name(format);
    if (!named) throw InputError("unknown_format", "unknown input format '" + format + "'", at_field("format"));
    f = *named;
  }
  return read_geometry(bytes, f);
}

}  // namespace varimesh::jobs
