#pragma once
// Reading and writing geometry files. The format is chosen by content sniffing
// (or an explicit name), never by a file extension alone.
#include <optional>
#include <string>
#include <string_view>

#include "mesh/types.h"

namespace varimesh {

enum class Format { Auto, Off, Obj, Ply, Stl, Xyz, Pwn, Draco, Medit, Vtu, Msh };

// "off", "obj", "ply", "stl", "xyz", "pwn", "drc", "mesh", "vtu", "msh"; nullopt otherwise.
std::optional<Format> format_from_name(std::string_view name);
std::string_view format_name(Format format);

// Guesses the format from the first bytes and, for STL, the size.
// Throws InputError("unknown_format") when nothing matches.
Format sniff_format(std::string_view bytes);

// What one file holds. Point-set files give a surface with no faces (normals in
// vertex_normals). Tetrahedral files fill `volume`, and `surface` holds its boundary.
struct Geometry {
  PolygonMesh surface;
  std::optional<TetMesh> volume;
  Format source_format = Format::Auto;

  bool is_volume() const { return volume.has_value(); }
  bool is_point_set() const { return !volume && surface.face_count() == 0; }
};

struct ReadOptions {
  // Readers stop with InputError("too_large") past these counts, so a forged
  // header cannot make the service allocate without bound.
  std::size_t max_vertices = 200'000'000;
  std::size_t max_faces = 400'000'000;
};

// Parses a file. Throws InputError with code, message and the line (text) or byte
// offset (binary) of the first problem: truncated data, NaN/Inf coordinates,
// out-of-range or negative indices, more data than the header declares, ...
Geometry read_geometry(std::string_view bytes, Format format = Format::Auto,
                       const ReadOptions& options = {});

struct WriteOptions {
  bool ascii = false;               // PLY: ascii or binary little endian; STL: ascii or binary
  int position_quantization = 14;   // Draco quantization bits for positions (0 = lossless float)
  int normal_quantization = 10;     // Draco quantization bits for normals
  int compression_level = 7;        // Draco speed/ratio trade-off, 0 (fast) .. 10 (small)
};

// Serialises geometry. Throws InputError("format_unsupported") when the format
// cannot represent the geometry (STL of a point set, VTU of a surface, ...).
// Tetrahedral geometry written to a surface format writes its boundary surface.
std::string write_geometry(const Geometry& geometry, Format format, const WriteOptions& options = {});

}  // namespace varimesh
