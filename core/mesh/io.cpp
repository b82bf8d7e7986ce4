// Format names, content sniffing and the read/write dispatch.
#include "mesh/io.h"

#include <array>
#include <utility>

#include "mesh/convert.h"
#include "mesh/draco_codec.h"
#include "mesh/io_detail.h"
#include "mesh/validate.h"

namespace varimesh {
namespace {

using namespace io_detail;

constexpr std::array<std::pair<Format, std::string_view>, 10> kNames{{
    {Format::Off, "off"},
    {Format::Obj, "obj"},
    {Format::Ply, "ply"},
    {Format::Stl, "stl"},
    {Format::Xyz, "xyz"},
    {Format::Pwn, "pwn"},
    {Format::Draco, "drc"},
    {Format::Medit, "mesh"},
    {Format::Vtu, "vtu"},
    {Format::Msh, "msh"},
}};

// Sniffing looks at the start of the file only.
constexpr std::size_t kSniffBytes = 64 * 1024;

bool is_obj_keyword(std::string_view token) {
  static constexpr std::array<std::string_view, 9> kKeywords{"v", "vn", "vt", "f", "o", "g",
                                                             "mtllib", "usemtl", "s"};
  return std::find(kKeywords.begin(), kKeywords.end(), token) != kKeywords.end();
}

// The first line is exactly `word` (ignoring trailing blanks / CR).
bool first_line_is(std::string_view bytes, std::string_view word) {
  if (!bytes.starts_with(word)) return false;
  for (std::size_t i = word.size(); i < bytes.size(); ++i) {
    if (bytes[i] == '\n') return true;
    if (!is_space(bytes[i])) return false;
  }
  return true;
}

// Number of columns when the line holds only numbers, 0 otherwise.
std::size_t numeric_columns(TextCursor& cursor, std::string_view first) {
  std::size_t columns = 0;
  for (std::string_view t = first; !t.empty(); t = cursor.token()) {
    double value = 0;
    if (parse_real(t, value) == NumberStatus::malformed) return 0;
    ++columns;
  }
  return columns;
}

Format sniff_text(std::string_view head) {
  TextCursor cursor(head);
  if (!cursor.next_line()) {
    // Only comments (a '#' line is OBJ's comment) or nothing at all.
    if (head.find('#') != std::string_view::npos) return Format::Obj;
    fail("unknown_format", "the file is empty or holds only blank lines");
  }
  const std::string_view first = cursor.token();
  if (is_off_keyword(first)) return Format::Off;
  if (first == "MeshVersionFormatted") return Format::Medit;
  if (first == "$MeshFormat") return Format::Msh;
  if ((first.starts_with("<?xml") || first.starts_with("<VTKFile")) &&
      head.find("VTKFile") != std::string_view::npos)
    return Format::Vtu;
  if (first == "solid") return Format::Stl;
  if (is_obj_keyword(first)) return Format::Obj;
  const std::size_t columns = numeric_columns(cursor, first);
  if (columns == 3) return Format::Xyz;
  if (columns == 6) return Format::Pwn;
  fail("unknown_format", "the file matches no supported format (it starts with " +
                             quote(first) + " on line " + std::to_string(cursor.line()) + ")");
}

}  // namespace

namespace io_detail {

bool is_exact_binary_stl(std::string_view bytes) {
  if (bytes.size() < 84) return false;
  const auto count = ByteReader(bytes, 80, false).read<std::uint32_t>({});
  return bytes.size() == 84 + 50 * std::uint64_t(count);
}

// Geomview's [ST][C][N][4][n]OFF prefixes; "4" and "n" are refused later by the reader.
bool is_off_keyword(std::string_view token) {
  if (!token.ends_with("OFF")) return false;
  token.remove_suffix(3);
  for (std::string_view prefix : {"ST", "C", "N", "4", "n"})
    if (token.starts_with(prefix)) token.remove_prefix(prefix.size());
  return token.empty();
}

}  // namespace io_detail

std::optional<Format> format_from_name(std::string_view name) {
  for (const auto& [format, format_name] : kNames)
    if (name == format_name) return format;
  return std::nullopt;
}

std::string_view format_name(Format format) {
  for (const auto& [candidate, name] : kNames)
    if (candidate == format) return name;
  return "auto";
}

Format sniff_format(std::string_view bytes) {
  if (first_line_is(bytes, "ply")) return Format::Ply;
  if (bytes.starts_with("DRACO")) return Format::Draco;
  // Before any text rule: a binary STL header is free text and may say "solid".
  if (is_exact_binary_stl(bytes)) return Format::Stl;
  return sniff_text(bytes.substr(0, kSniffBytes));
}

Geometry read_geometry(std::string_view bytes, Format format, const ReadOptions& options) {
  if (format == Format::Auto) format = sniff_format(bytes);
  Geometry geometry;
  switch (format) {
    case Format::Off: geometry = read_off(bytes, options); break;
    case Format::Obj: geometry = read_obj(bytes, options); break;
    case Format::Ply: geometry = read_ply(bytes, options); break;
    case Format::Stl: geometry = read_stl(bytes, options); break;
    case Format::Xyz: geometry = read_xyz(bytes, false, options); break;
    case Format::Pwn: geometry = read_xyz(bytes, true, options); break;
    case Format::Medit: geometry = read_medit(bytes, options); break;
    case Format::Draco: geometry = decode_draco(bytes); break;
    case Format::Vtu:
    case Format::Msh:
      fail("format_unsupported",
           "reading " + std::string(format_name(format)) + " files is not supported (write only)");
    case Format::Auto: break;  // replaced by the sniffed format above
  }
  require_coordinates_in_range(geometry.surface.positions);
  if (geometry.volume) require_coordinates_in_range(geometry.volume->positions);
  geometry.source_format = format;
  return geometry;
}

std::string write_geometry(const Geometry& geometry, Format format, const WriteOptions& options) {
  if (format == Format::Auto) format = geometry.source_format;
  const std::string name(format_name(format));

  if (format == Format::Medit || format == Format::Vtu || format == Format::Msh) {
    if (!geometry.volume)
      fail("format_unsupported",
           name + " holds tetrahedral meshes; this geometry is a " +
               (geometry.is_point_set() ? "point set" : "surface"));
    if (format == Format::Medit) return write_medit(*geometry.volume);
    return format == Format::Vtu ? write_vtu(*geometry.volume) : write_msh(*geometry.volume);
  }

  PolygonMesh boundary;
  if (geometry.volume) boundary = boundary_surface(*geometry.volume);
  const PolygonMesh& surface = geometry.volume ? boundary : geometry.surface;

  switch (format) {
    case Format::Off: return write_off(surface);
    case Format::Obj: return write_obj(surface);
    case Format::Ply: return write_ply(surface, options.ascii);
    case Format::Stl:
      if (surface.face_count() == 0)
        fail("format_unsupported", "stl holds triangles only; this geometry is a point set");
      return write_stl(surface, options.ascii);
    case Format::Xyz: return write_xyz(surface, false);
    case Format::Pwn:
      if (!has_vertex_normals(surface))
        fail("format_unsupported", "pwn needs a normal per point; this geometry has none");
      return write_xyz(surface, true);
    case Format::Draco: return encode_draco(surface, options);
    default: break;
  }
  fail("unknown_format", "no output format was given");
}

}  // namespace varimesh
