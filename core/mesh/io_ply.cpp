// PLY (Stanford polygon file): ascii, binary_little_endian and binary_big_endian.
// Reads vertex x y z [nx ny nz] [label] and face vertex_indices|vertex_index
// [label]; every other property and element is skipped according to its type.
#include <cmath>
#include <optional>

#include "mesh/io_detail.h"

namespace varimesh::io_detail {
namespace {

// ---------------------------------------------------------------- header

enum class PlyType { int8, uint8, int16, uint16, int32, uint32, float32, float64 };
enum class PlyEncoding { ascii, binary_little_endian, binary_big_endian };

struct TypeName {
  PlyType type;
  std::string_view name, alias;
};
constexpr TypeName kTypes[] = {
    {PlyType::int8, "char", "int8"},       {PlyType::uint8, "uchar", "uint8"},
    {PlyType::int16, "short", "int16"},    {PlyType::uint16, "ushort", "uint16"},
    {PlyType::int32, "int", "int32"},      {PlyType::uint32, "uint", "uint32"},
    {PlyType::float32, "float", "float32"}, {PlyType::float64, "double", "float64"},
};

std::size_t type_size(PlyType type) {
  switch (type) {
    case PlyType::int8: case PlyType::uint8: return 1;
    case PlyType::int16: case PlyType::uint16: return 2;
    case PlyType::int32: case PlyType::uint32: case PlyType::float32: return 4;
    case PlyType::float64: return 8;
  }
  return 0;
}

bool is_float(PlyType type) { return type == PlyType::float32 || type == PlyType::float64; }

// What the reader does with a property.
enum class Role { skip, x, y, z, nx, ny, nz, label, vertex_indices };

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::float32;  // of the value, or of the list items
  std::optional<PlyType> list_count;  // set for list properties
  Role role = Role::skip;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;

  // Smallest possible binary record: scalars plus the count of each list.
  std::size_t min_binary_bytes() const {
    std::size_t bytes = 0;
    for (const PlyProperty& p : properties) bytes += type_size(p.list_count.value_or(p.type));
    return bytes;
  }
  bool has(Role role) const {
    for (const PlyProperty& p : properties)
      if (p.role == role) return true;
    return false;
  }
};

struct PlyHeader {
  PlyEncoding encoding = PlyEncoding::ascii;
  std::vector<PlyElement> elements;
  std::size_t body_offset = 0;
  std::int64_t body_line = 0;  // lines before the body, for ascii line numbers
};

PlyType parse_type(TextCursor& cursor, std::string_view token) {
  for (const TypeName& t : kTypes)
    if (token == t.name || token == t.alias) return t.type;
  fail_at("malformed_header", cursor.place(), {}, "unknown PLY property type " + quote(token));
}

Role role_of(std::string_view element, const PlyProperty& p) {
  const bool list = p.list_count.has_value();
  if (element == "vertex" && !list) {
    static constexpr std::pair<std::string_view, Role> kVertexRoles[] = {
        {"x", Role::x},   {"y", Role::y},   {"z", Role::z},        {"nx", Role::nx},
        {"ny", Role::ny}, {"nz", Role::nz}, {"label", Role::label}};
    for (const auto& [name, role] : kVertexRoles)
      if (p.name == name) return role;
  }
  if (element == "face") {
    if (list && (p.name == "vertex_indices" || p.name == "vertex_index")) return Role::vertex_indices;
    if (!list && p.name == "label") return Role::label;
  }
  return Role::skip;
}

void read_format_line(TextCursor& cursor, PlyHeader& header) {
  const std::string_view name = cursor.token();
  if (name == "ascii") header.encoding = PlyEncoding::ascii;
  else if (name == "binary_little_endian") header.encoding = PlyEncoding::binary_little_endian;
  else if (name == "binary_big_endian") header.encoding = PlyEncoding::binary_big_endian;
  else fail_at("malformed_header", cursor.place(), {}, "unknown PLY format " + quote(name));
}

void read_element_line(TextCursor& cursor, PlyHeader& header, const ReadOptions& options) {
  PlyElement element;
  element.name = std::string(cursor.token());
  const std::string_view count = cursor.token();
  std::int64_t value = 0;
  if (element.name.empty() || !parse_integer(count, value) || value < 0)
    fail_at("malformed_header", cursor.place(), {},
            "expected 'element <name> <count>', found " + quote(element.name + " " + std::string(count)));
  element.count = std::uint64_t(value);
  for (const PlyElement& other : header.elements)
    if (other.name == element.name)
      fail_at("malformed_header", cursor.place(), {}, "element " + quote(element.name) + " appears twice");
  if (element.name == "vertex") check_count(element.count, options.max_vertices, "vertices", cursor.place());
  if (element.name == "face") check_count(element.count, options.max_faces, "faces", cursor.place());
  header.elements.push_back(std::move(element));
}

void read_property_line(TextCursor& cursor, PlyHeader& header) {
  if (header.elements.empty())
    fail_at("malformed_header", cursor.place(), {}, "a property comes before any element");
  PlyElement& element = header.elements.back();
  PlyProperty property;
  std::string_view type = cursor.token();
  if (type == "list") {
    property.list_count = parse_type(cursor, cursor.token());
    if (is_float(*property.list_count))
      fail_at("malformed_header", cursor.place(), {}, "a list count must have an integer type");
    type = cursor.token();
  }
  property.type = parse_type(cursor, type);
  property.name = std::string(cursor.token());
  if (property.name.empty())
    fail_at("malformed_header", cursor.place(), {}, "a property has no name");
  property.role = role_of(element.name, property);
  if (element.has(property.role)) property.role = Role::skip;  // the first of duplicates wins
  if (property.role == Role::vertex_indices && is_float(property.type))
    fail_at("malformed_header", cursor.place(), {}, "face vertex indices must have an integer type");
  element.properties.push_back(std::move(property));
}

void check_elements(const PlyHeader& header, Place place) {
  bool seen_vertex = false;
  for (const PlyElement& e : header.elements) {
    if (e.name == "vertex") {
      seen_vertex = true;
      if (!e.has(Role::x) || !e.has(Role::y) || !e.has(Role::z))
        fail_at("malformed_header", place, {}, "the vertex element lacks an x, y or z property");
    }
    if (e.name == "face") {
      if (!seen_vertex)
        fail_at("malformed_header", place, {}, "the face element must come after the vertex element");
      if (!e.has(Role::vertex_indices))
        fail_at("malformed_header", place, {},
                "the face element has no 'vertex_indices' or 'vertex_index' list");
    }
  }
  if (!seen_vertex) fail("empty", "the PLY file has no vertex element");
}

PlyHeader read_header(std::string_view bytes, const ReadOptions& options) {
  TextCursor cursor(bytes, '\0');
  if (!cursor.next_line() || cursor.token() != "ply" || !cursor.line_done())
    fail_at("malformed_header", Place::at_line(1), {}, "a PLY file must start with the line 'ply'");
  PlyHeader header;
  bool has_format = false;
  for (;;) {
    if (!cursor.next_line())
      fail_at("malformed_header", cursor.place(), {}, "the PLY header has no 'end_header' line");
    const std::string_view keyword = cursor.token();
    if (keyword == "end_header") break;
    if (keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "format") {
      read_format_line(cursor, header);
      has_format = true;
    } else if (keyword == "element") {
      read_element_line(cursor, header, options);
    } else if (keyword == "property") {
      read_property_line(cursor, header);
    } else {
      fail_at("malformed_header", cursor.place(), {}, "unknown PLY header line " + quote(keyword));
    }
  }
  if (!has_format) fail_at("malformed_header", cursor.place(), {}, "the PLY header has no format line");
  check_elements(header, cursor.place());
  header.body_offset = cursor.next_line_offset();
  header.body_line = cursor.line();
  return header;
}

// ---------------------------------------------------------------- value sources

// A float-typed value used as an integer (a label) must be integral.
std::int64_t integral(double value, Place place, Element element, std::string_view what) {
  if (std::trunc(value) != value || std::fabs(value) > 9.0e15)
    fail_at("malformed_number", place, element,
            describe(element) + ": " + std::string(what) + " is not an integer");
  return std::int64_t(value);
}

// Values from the ascii body: one record per line.
class AsciiSource {
 public:
  AsciiSource(std::string_view bytes, const PlyHeader& header)
      : cursor_(bytes, '\0', header.body_offset, header.body_line) {}

  void check_room(const PlyElement&) {}  // each record needs a line; the loop ends at EOF
  void begin_record(const PlyElement& e, std::uint64_t index) {
    if (!cursor_.next_line()) cursor_.fail_truncated(index, e.count, quote(e.name) + " elements");
  }
  void end_record(Element element, const PlyElement& e) {
    cursor_.expect_line_end(element, "the header's " + std::to_string(e.properties.size()) + " properties");
  }
  double real(PlyType, Element element, std::string_view what) { return cursor_.real(element, what); }
  std::int64_t integer(PlyType type, Element element, std::string_view what) {
    if (!is_float(type)) return cursor_.integer(element, what);
    return integral(cursor_.real(element, what), place(), element, what);
  }
  void skip(const PlyProperty& p, Element element) {
    const std::uint64_t items = p.list_count ? cursor_.count(element, p.name + " count") : 1;
    for (std::uint64_t i = 0; i < items; ++i)
      if (cursor_.token().empty()) cursor_.fail_missing(element, "value of " + p.name);
  }
  void require_items(std::uint64_t, PlyType, Element) {}  // a short line ends the list
  void expect_end() { cursor_.expect_end_of_text("last PLY element"); }
  Place place() const { return cursor_.place(); }
  std::size_t bytes_left() const { return cursor_.bytes_left(); }
  std::size_t min_record_bytes(const PlyElement& e) const { return 2 * e.properties.size(); }

 private:
  TextCursor cursor_;
};

// Values from a binary body of either byte order.
class BinarySource {
 public:
  BinarySource(std::string_view bytes, std::size_t offset, bool big_endian)
      : reader_(bytes, offset, big_endian) {}

  // Refuses a count the remaining bytes cannot hold, before allocating for it.
  void check_room(const PlyElement& e) {
    const std::size_t min_bytes = e.min_binary_bytes();
    if (min_bytes > 0 && e.count > reader_.bytes_left() / min_bytes)
      fail_at("truncated", reader_.place(), {},
              "the header declares " + std::to_string(e.count) + " " + quote(e.name) +
                  " elements of at least " + std::to_string(min_bytes) + " bytes each, but only " +
                  std::to_string(reader_.bytes_left()) + " bytes follow");
  }
  void begin_record(const PlyElement&, std::uint64_t) { record_start_ = reader_.offset(); }
  void end_record(Element, const PlyElement&) {}
  double real(PlyType type, Element element, std::string_view what) {
    const double value = read_scalar(type, element);
    if (!std::isfinite(value))
      fail_at("non_finite", place(), element,
              describe(element) + " has a non-finite " + std::string(what) + " '" +
                  (std::isnan(value) ? "nan" : "inf") + "'");
    return value;
  }
  std::int64_t integer(PlyType type, Element element, std::string_view what) {
    const double value = read_scalar(type, element);
    if (!is_float(type)) return std::int64_t(value);  // exact: at most 32-bit integers
    return integral(value, place(), element, what);
  }
  void skip(const PlyProperty& p, Element element) {
    const std::int64_t items = p.list_count ? integer(*p.list_count, element, p.name + " count") : 1;
    if (items < 0)
      fail_at("malformed_number", place(), element,
              describe(element) + ": " + p.name + " count " + std::to_string(items) + " is negative");
    reader_.skip(std::uint64_t(items) * type_size(p.type), element);  // items < 2^32: no overflow
  }
  // Before reading a list: a forged count fails here, as truncated.
  void require_items(std::uint64_t items, PlyType type, Element element) {
    reader_.require(items * type_size(type), element);
  }
  void expect_end() const { reader_.expect_end("last PLY element"); }
  Place place() const { return Place::at_byte(record_start_); }
  std::size_t bytes_left() const { return reader_.bytes_left(); }
  std::size_t min_record_bytes(const PlyElement& e) const { return e.min_binary_bytes(); }

 private:
  double read_scalar(PlyType type, Element element) {
    switch (type) {
      case PlyType::int8: return reader_.read<std::int8_t>(element);
      case PlyType::uint8: return reader_.read<std::uint8_t>(element);
      case PlyType::int16: return reader_.read<std::int16_t>(element);
      case PlyType::uint16: return reader_.read<std::uint16_t>(element);
      case PlyType::int32: return reader_.read<std::int32_t>(element);
      case PlyType::uint32: return reader_.read<std::uint32_t>(element);
      case PlyType::float32: return reader_.read<float>(element);
      case PlyType::float64: return reader_.read<double>(element);
    }
    return 0;
  }

  ByteReader reader_;
  std::size_t record_start_ = 0;
};

// ---------------------------------------------------------------- body

template <class Source>
class PlyBody {
 public:
  PlyBody(Source& source, PolygonMesh& mesh) : source_(source), mesh_(mesh) {}

  void read(const PlyHeader& header) {
    for (const PlyElement& e : header.elements) {
      if (e.properties.empty()) continue;  // no bytes, nothing to read
      source_.check_room(e);
      if (e.name == "vertex") vertices(e);
      else if (e.name == "face") faces(e);
      else skip_element(e);
    }
    source_.expect_end();
  }

 private:
  void vertices(const PlyElement& e) {
    const bool normals = e.has(Role::nx) && e.has(Role::ny) && e.has(Role::nz);
    const bool labels = e.has(Role::label);
    reserve(mesh_.positions, e);
    if (normals) reserve(mesh_.vertex_normals, e);
    if (labels) reserve(mesh_.vertex_labels, e);
    for (std::uint64_t v = 0; v < e.count; ++v) {
      CancellationScope::poll(v);
      const Element element{"vertex", std::int64_t(v)};
      source_.begin_record(e, v);
      Point3 p{0, 0, 0};
      Vector3 n{0, 0, 0};
      for (const PlyProperty& prop : e.properties) {
        switch (prop.role) {
          case Role::x: p[0] = source_.real(prop.type, element, "coordinate"); break;
          case Role::y: p[1] = source_.real(prop.type, element, "coordinate"); break;
          case Role::z: p[2] = source_.real(prop.type, element, "coordinate"); break;
          case Role::nx: n[0] = source_.real(prop.type, element, "normal component"); break;
          case Role::ny: n[1] = source_.real(prop.type, element, "normal component"); break;
          case Role::nz: n[2] = source_.real(prop.type, element, "normal component"); break;
          case Role::label: mesh_.vertex_labels.push_back(label(prop, element)); break;
          default: source_.skip(prop, element); break;
        }
      }
      source_.end_record(element, e);
      mesh_.positions.push_back(p);
      if (normals) mesh_.vertex_normals.push_back(n);
    }
  }

  void faces(const PlyElement& e) {
    const bool labels = e.has(Role::label);
    reserve(mesh_.face_start, e);
    reserve(mesh_.face_vertices, e, 3);
    if (labels) reserve(mesh_.face_labels, e);
    for (std::uint64_t f = 0; f < e.count; ++f) {
      CancellationScope::poll(f);
      const Element element{"face", std::int64_t(f)};
      source_.begin_record(e, f);
      for (const PlyProperty& prop : e.properties) {
        switch (prop.role) {
          case Role::vertex_indices: face_indices(prop, element); break;
          case Role::label: mesh_.face_labels.push_back(label(prop, element)); break;
          default: source_.skip(prop, element); break;
        }
      }
      source_.end_record(element, e);
    }
  }

  void face_indices(const PlyProperty& prop, Element element) {
    const std::int64_t degree = source_.integer(*prop.list_count, element, "vertex count");
    check_face_degree(std::uint64_t(std::max<std::int64_t>(degree, 0)), element, source_.place());
    source_.require_items(std::uint64_t(degree), prop.type, element);
    for (std::int64_t k = 0; k < degree; ++k) {
      const std::int64_t value = source_.integer(prop.type, element, "vertex index");
      mesh_.face_vertices.push_back(
          checked_vertex_index(value, mesh_.vertex_count(), element.index, source_.place()));
    }
    check_corner_total(mesh_.face_vertices.size(), source_.place());
    mesh_.face_start.push_back(Index(mesh_.face_vertices.size()));
  }

  Index label(const PlyProperty& prop, Element element) {
    return checked_label(source_.integer(prop.type, element, "label"), source_.place(), element, "label");
  }

  void skip_element(const PlyElement& e) {
    for (std::uint64_t i = 0; i < e.count; ++i) {
      CancellationScope::poll(i);
      const Element element{e.name, std::int64_t(i)};
      source_.begin_record(e, i);
      for (const PlyProperty& prop : e.properties) source_.skip(prop, element);
      source_.end_record(element, e);
    }
  }

  template <class T>
  void reserve(std::vector<T>& v, const PlyElement& e, std::size_t per_record = 1) {
    reserve_bounded(v, e.count, source_.bytes_left(), source_.min_record_bytes(e), per_record);
  }

  Source& source_;
  PolygonMesh& mesh_;
};

template <class Source>
void read_body(Source source, const PlyHeader& header, PolygonMesh& mesh) {
  PlyBody<Source>(source, mesh).read(header);
}

// ---------------------------------------------------------------- writer

// Writes values either as ascii text or as little-endian binary.
class PlySink {
 public:
  PlySink(std::string& out, bool ascii) : out_(out), ascii_(ascii) {}

  void real(double v) {
    if (!ascii_) return append_le(out_, v);
    separate();
    append_real(out_, v);
  }
  void int32(std::int32_t v) {
    if (!ascii_) return append_le(out_, v);
    separate();
    append_integer(out_, v);
  }
  void count(std::size_t n, bool wide) {
    if (!ascii_) return wide ? append_le(out_, std::uint32_t(n)) : append_le(out_, std::uint8_t(n));
    separate();
    append_integer(out_, std::int64_t(n));
  }
  void end_record() {
    if (ascii_) out_ += '\n';
    first_ = true;
  }

 private:
  void separate() {
    if (!first_) out_ += ' ';
    first_ = false;
  }
  std::string& out_;
  bool ascii_;
  bool first_ = true;
};

std::size_t max_degree(const PolygonMesh& mesh) {
  std::size_t degree = 0;
  for (std::size_t f = 0; f < mesh.face_count(); ++f) degree = std::max(degree, mesh.degree(f));
  return degree;
}

std::string ply_header(const PolygonMesh& mesh, bool ascii, bool wide_counts) {
  std::string h = "ply\nformat ";
  h += ascii ? "ascii" : "binary_little_endian";
  h += " 1.0\ncomment written by varimesh\nelement vertex " + std::to_string(mesh.vertex_count()) +
       "\nproperty double x\nproperty double y\nproperty double z\n";
  if (has_vertex_normals(mesh)) h += "property double nx\nproperty double ny\nproperty double nz\n";
  if (has_vertex_labels(mesh)) h += "property int label\n";
  if (mesh.face_count() > 0) {
    h += "element face " + std::to_string(mesh.face_count()) + "\n";
    h += wide_counts ? "property list uint int vertex_indices\n" : "property list uchar int vertex_indices\n";
    if (has_face_labels(mesh)) h += "property int label\n";
  }
  return h + "end_header\n";
}

}  // namespace

Geometry read_ply(std::string_view bytes, const ReadOptions& options) {
  const PlyHeader header = read_header(bytes, options);
  Geometry geometry;
  PolygonMesh& mesh = geometry.surface;
  switch (header.encoding) {
    case PlyEncoding::ascii:
      read_body(AsciiSource(bytes, header), header, mesh);
      break;
    case PlyEncoding::binary_little_endian:
      read_body(BinarySource(bytes, header.body_offset, false), header, mesh);
      break;
    case PlyEncoding::binary_big_endian:
      read_body(BinarySource(bytes, header.body_offset, true), header, mesh);
      break;
  }
  require_vertices(mesh.vertex_count(), "PLY");
  return geometry;
}

std::string write_ply(const PolygonMesh& mesh, bool ascii) {
  const bool wide_counts = max_degree(mesh) > 255;
  const bool normals = has_vertex_normals(mesh);
  const bool vertex_labels = has_vertex_labels(mesh);
  const bool face_labels = has_face_labels(mesh);
  std::string out = ply_header(mesh, ascii, wide_counts);
  out.reserve(out.size() + mesh.vertex_count() * (normals ? 56 : 28) + mesh.face_vertices.size() * 8 +
              mesh.face_count() * 8);
  PlySink sink(out, ascii);
  for (std::size_t v = 0; v < mesh.vertex_count(); ++v) {
    for (double c : mesh.positions[v]) sink.real(c);
    if (normals)
      for (double c : mesh.vertex_normals[v]) sink.real(c);
    if (vertex_labels) sink.int32(mesh.vertex_labels[v]);
    sink.end_record();
  }
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    sink.count(mesh.degree(f), wide_counts);
    for (std::size_t k = 0; k < mesh.degree(f); ++k) sink.int32(mesh.face(f)[k]);
    if (face_labels) sink.int32(mesh.face_labels[f]);
    sink.end_record();
  }
  return out;
}

}  // namespace varimesh::io_detail
