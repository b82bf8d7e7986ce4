#include "mesh/draco_codec.h"

#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <new>
#include <numeric>
#include <stdexcept>

#include "common/error.h"
#include "mesh/convert.h"
#include "mesh/mesh_topology.h"

namespace varimesh {
namespace {

constexpr const char* kFaceLabel = "face_label";
constexpr const char* kVertexLabel = "vertex_label";

// ---------------------------------------------------------------- encoding

[[noreturn]] void invalid_option(const char* field, const std::string& allowed, int value) {
  InputError::Location where;
  where.field = field;
  throw InputError("invalid_parameter",
                   std::string(field) + " must be " + allowed + ", not " + std::to_string(value), where);
}

void check_options(const WriteOptions& o) {
  if (o.position_quantization < 0 || o.position_quantization > 30)
    invalid_option("position_quantization", "between 0 and 30", o.position_quantization);
  // Octahedral normal coding needs at least 2 bits.
  if (o.normal_quantization < 0 || o.normal_quantization == 1 || o.normal_quantization > 30)
    invalid_option("normal_quantization", "0 or between 2 and 30", o.normal_quantization);
  if (o.compression_level < 0 || o.compression_level > 10)
    invalid_option("compression_level", "between 0 and 10", o.compression_level);
}

void check_sizes(const PolygonMesh& mesh) {
  const auto fits = [&](std::size_t n, std::size_t expected) { return n == 0 || n == expected; };
  if (!fits(mesh.vertex_normals.size(), mesh.vertex_count()) ||
      !fits(mesh.vertex_labels.size(), mesh.vertex_count()) ||
      !fits(mesh.face_labels.size(), mesh.face_count()))
    throw InputError("malformed_mesh", "normals or labels do not match the vertex or face count");
}

// Draco points and how they map to our vertices. Where faces carry labels a
// vertex becomes one point per distinct label of its faces, so the label can
// be a point attribute that is constant over each face; elsewhere point = vertex.
struct PointLayout {
  std::vector<Index> vertex_of_point;
  std::vector<Index> label_of_point;  // index into `labels`
  std::vector<Index> labels;          // distinct face labels, ascending
  std::vector<Index> point_of_corner; // 3 per triangle
};

PointLayout one_point_per_vertex(std::size_t vertex_count, const TriangleMesh& triangles) {
  PointLayout layout;
  layout.vertex_of_point.resize(vertex_count);
  std::iota(layout.vertex_of_point.begin(), layout.vertex_of_point.end(), Index(0));
  for (const auto& t : triangles.triangles)
    layout.point_of_corner.insert(layout.point_of_corner.end(), t.begin(), t.end());
  return layout;
}

PointLayout one_point_per_vertex_and_label(const TriangleMesh& triangles) {
  PointLayout layout;
  layout.labels = triangles.face_labels;
  std::sort(layout.labels.begin(), layout.labels.end());
  layout.labels.erase(std::unique(layout.labels.begin(), layout.labels.end()), layout.labels.end());

  // Sort the corners by (vertex, label); each distinct pair is one point.
  std::vector<std::pair<std::uint64_t, Index>> corners;
  corners.reserve(3 * triangles.face_count());
  for (std::size_t f = 0; f < triangles.face_count(); ++f) {
    const auto label = std::uint64_t(
        std::lower_bound(layout.labels.begin(), layout.labels.end(), triangles.face_labels[f]) -
        layout.labels.begin());
    for (int k = 0; k < 3; ++k)
      corners.push_back({std::uint64_t(triangles.triangles[f][k]) << 32 | label, Index(3 * f + k)});
  }
  std::sort(corners.begin(), corners.end());
  layout.point_of_corner.resize(corners.size());
  for (std::size_t i = 0; i < corners.size(); ++i) {
    if (i == 0 || corners[i].first != corners[i - 1].first) {
      layout.vertex_of_point.push_back(Index(corners[i].first >> 32));
      layout.label_of_point.push_back(Index(corners[i].first & 0xffffffffu));
    }
    layout.point_of_corner[std::size_t(corners[i].second)] = Index(layout.vertex_of_point.size() - 1);
  }
  return layout;
}

// Adds an attribute with `count` values value(i) -> std::array<T, N>. Points
// map to values through `value_of_point`, or one to one when it is null.
template <class T, int N, class Value>
int add_attribute(draco::PointCloud& cloud, draco::GeometryAttribute::Type type,
                  draco::DataType data_type, std::size_t count, Value&& value,
                  const std::vector<Index>* value_of_point) {
  draco::GeometryAttribute attribute;
  attribute.Init(type, nullptr, N, data_type, false, sizeof(T) * N, 0);
  const int id = cloud.AddAttribute(attribute, value_of_point == nullptr, count);
  draco::PointAttribute& added = *cloud.attribute(id);
  for (std::size_t i = 0; i < count; ++i) {
    const std::array<T, N> v = value(i);
    added.SetAttributeValue(draco::AttributeValueIndex(std::uint32_t(i)), v.data());
  }
  if (value_of_point)
    for (std::size_t p = 0; p < value_of_point->size(); ++p)
      added.SetPointMapEntry(draco::PointIndex(std::uint32_t(p)),
                             draco::AttributeValueIndex(std::uint32_t((*value_of_point)[p])));
  return id;
}

void name_attribute(draco::PointCloud& cloud, int id, const char* name) {
  auto metadata = std::make_unique<draco::AttributeMetadata>();
  metadata->AddEntryString("name", name);
  cloud.AddAttributeMetadata(id, std::move(metadata));
}

std::array<float, 3> to_float(const std::array<double, 3>& v) {
  return {float(v[0]), float(v[1]), float(v[2])};
}

void add_vertex_attributes(draco::PointCloud& cloud, const PolygonMesh& mesh,
                           const std::vector<Index>* vertex_of_point) {
  const std::size_t n = mesh.vertex_count();
  add_attribute<float, 3>(cloud, draco::GeometryAttribute::POSITION, draco::DT_FLOAT32, n,
                          [&](std::size_t v) { return to_float(mesh.positions[v]); }, vertex_of_point);
  if (!mesh.vertex_normals.empty())
    add_attribute<float, 3>(cloud, draco::GeometryAttribute::NORMAL, draco::DT_FLOAT32, n,
                            [&](std::size_t v) { return to_float(mesh.vertex_normals[v]); },
                            vertex_of_point);
  if (!mesh.vertex_labels.empty()) {
    const int id = add_attribute<std::int32_t, 1>(
        cloud, draco::GeometryAttribute::GENERIC, draco::DT_INT32, n,
        [&](std::size_t v) { return std::array<std::int32_t, 1>{mesh.vertex_labels[v]}; },
        vertex_of_point);
    name_attribute(cloud, id, kVertexLabel);
  }
}

void configure(draco::Encoder& encoder, const WriteOptions& options) {
  const int speed = 10 - options.compression_level;
  encoder.SetSpeedOptions(speed, speed);
  if (options.position_quantization > 0)
    encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, options.position_quantization);
  if (options.normal_quantization > 0)
    encoder.SetAttributeQuantization(draco::GeometryAttribute::NORMAL, options.normal_quantization);
}

draco::Status encode_points(const PolygonMesh& mesh, draco::Encoder& encoder,
                            draco::EncoderBuffer& out) {
  draco::PointCloud cloud;
  cloud.set_num_points(std::uint32_t(mesh.vertex_count()));
  add_vertex_attributes(cloud, mesh, nullptr);
  return encoder.EncodePointCloudToBuffer(cloud, &out);
}

draco::Status encode_triangles(const PolygonMesh& mesh, draco::Encoder& encoder,
                               draco::EncoderBuffer& out) {
  const TriangleMesh triangles = triangulate(mesh);
  const bool labelled = !triangles.face_labels.empty();
  if (labelled && triangles.face_labels.size() != triangles.face_count())
    throw std::logic_error("triangulate() did not give one label per triangle");
  const PointLayout layout = labelled ? one_point_per_vertex_and_label(triangles)
                                      : one_point_per_vertex(mesh.vertex_count(), triangles);
  draco::Mesh draco_mesh;
  draco_mesh.set_num_points(std::uint32_t(layout.vertex_of_point.size()));
  draco_mesh.SetNumFaces(triangles.face_count());
  for (std::size_t f = 0; f < triangles.face_count(); ++f) {
    draco::Mesh::Face face;
    for (int k = 0; k < 3; ++k)
      face[k] = draco::PointIndex(std::uint32_t(layout.point_of_corner[3 * f + k]));
    draco_mesh.SetFace(draco::FaceIndex(std::uint32_t(f)), face);
  }
  add_vertex_attributes(draco_mesh, mesh, &layout.vertex_of_point);
  if (labelled) {
    const int id = add_attribute<std::int32_t, 1>(
        draco_mesh, draco::GeometryAttribute::GENERIC, draco::DT_INT32, layout.labels.size(),
        [&](std::size_t i) { return std::array<std::int32_t, 1>{layout.labels[i]}; },
        &layout.label_of_point);
    name_attribute(draco_mesh, id, kFaceLabel);
    // Edgebreaker then codes the connectivity once and the label borders as
    // attribute seams. The sequential coder and the seam-splitting fast
    // edgebreaker (speed >= 6) would instead duplicate the border vertices.
    encoder.SetEncodingMethod(draco::MESH_EDGEBREAKER_ENCODING);
    encoder.options().SetGlobalBool("split_mesh_on_seams", false);
  }
  return encoder.EncodeMeshToBuffer(draco_mesh, &out);
}

// ---------------------------------------------------------------- decoding

[[noreturn]] void malformed(const std::string& message) {
  throw InputError("malformed_draco", "Draco data could not be decoded: " + message);
}

// Draco sizes its buffers from counts near the start of the stream before it
// reads the data they describe, and decodes metadata recursively with sizes it
// does not check: a few hundred hostile bytes can make it allocate gigabytes
// or overflow the stack. So the header, the metadata and the first counts are
// read here (bitstream 1.x and 2.x layouts) and bounded by the input size.
class StreamReader {
 public:
  explicit StreamReader(std::string_view bytes) : bytes_(bytes) {}

  std::uint8_t u8() {
    need(1);
    return std::uint8_t(bytes_[pos_++]);
  }
  std::uint32_t u32() {  // little endian, like Draco's raw Decode()
    std::uint32_t value = 0;
    for (int i = 0; i < 4; ++i) value |= std::uint32_t(u8()) << (8 * i);
    return value;
  }
  // Draco's DecodeVarint<uint32_t>: 7 bits per byte, low bits first, at most 6 bytes.
  std::uint32_t varint() {
    std::uint64_t value = 0;
    for (int i = 0; i < 6; ++i) {
      const std::uint8_t byte = u8();
      value |= std::uint64_t(byte & 0x7f) << (7 * i);
      if (!(byte & 0x80)) return std::uint32_t(value);
    }
    malformed("a variable-length integer is too long");
  }
  void skip(std::uint64_t n) {
    need(n);
    pos_ += std::size_t(n);
  }

 private:
  void need(std::uint64_t n) const {
    if (n > bytes_.size() - pos_) malformed("the data ends early");
  }
  std::string_view bytes_;
  std::size_t pos_ = 0;
};

constexpr int kMaxMetadataDepth = 32;
constexpr std::uint64_t kMaxElementsPerByte = 32;  // a flat regular grid reaches about 11
constexpr std::uint64_t kElementSlack = 1 << 16;

void skip_metadata(StreamReader& in, int depth) {
  if (depth > kMaxMetadataDepth) malformed("metadata is nested too deeply");
  for (std::uint32_t entries = in.varint(); entries > 0; --entries) {
    in.skip(in.u8());      // name
    in.skip(in.varint());  // value
  }
  for (std::uint32_t children = in.varint(); children > 0; --children) {
    in.skip(in.u8());  // name
    skip_metadata(in, depth + 1);
  }
}

void skip_geometry_metadata(StreamReader& in) {
  for (std::uint32_t attributes = in.varint(); attributes > 0; --attributes) {
    in.varint();  // attribute unique id
    skip_metadata(in, 0);
  }
  skip_metadata(in, 0);
}

// The most points, vertices or faces the stream declares; 0 for layouts this
// reader does not know, which are left to Draco.
std::uint64_t declared_elements(std::string_view bytes) {
  if (bytes.substr(0, 5) != "DRACO") malformed("not Draco data");
  StreamReader in(bytes);
  in.skip(5);
  const unsigned major = in.u8();
  const unsigned minor = in.u8();
  const unsigned version = major << 8 | minor;  // DRACO_BITSTREAM_VERSION
  const std::uint8_t geometry = in.u8();
  const std::uint8_t method = in.u8();
  const unsigned flags_low = in.u8();
  const unsigned flags = flags_low | unsigned(in.u8()) << 8;
  if (version >= 0x0103 && (flags & 0x8000)) skip_geometry_metadata(in);
  const auto count = [&] { return version < 0x0200 ? in.u32() : in.varint(); };

  if (geometry == draco::POINT_CLOUD) return in.u32();
  if (geometry != draco::TRIANGULAR_MESH) return 0;
  if (method == draco::MESH_SEQUENTIAL_ENCODING) {
    const std::uint64_t faces = version < 0x0202 ? in.u32() : in.varint();
    const std::uint64_t points = version < 0x0202 ? in.u32() : in.varint();
    return std::max(faces, points);
  }
  if (method != draco::MESH_EDGEBREAKER_ENCODING) return 0;
  in.u8();                             // traversal decoder type
  if (version < 0x0202) count();       // new vertices
  const std::uint64_t vertices = count();
  const std::uint64_t faces = count();
  in.u8();                             // attribute data count
  count();                             // symbols
  const std::uint64_t split_vertices = count();
  return std::max(vertices + split_vertices, faces);
}

void check_declared_sizes(std::string_view bytes) {
  const std::uint64_t declared = declared_elements(bytes);
  if (declared > kMaxElementsPerByte * bytes.size() + kElementSlack)
    malformed("it declares " + std::to_string(declared) + " elements in only " +
              std::to_string(bytes.size()) + " bytes");
}

// Every point must map to a stored value of a numeric type, whatever the input
// claimed (reading a DT_BOOL value that is not 0 or 1 is undefined behaviour).
void check_mapping(const draco::PointCloud& cloud, const draco::PointAttribute& attribute) {
  const draco::DataType type = attribute.data_type();
  if (type == draco::DT_INVALID || type == draco::DT_BOOL || type >= draco::DT_TYPES_COUNT)
    malformed("an attribute has no numeric type");
  const std::uint32_t points = cloud.num_points();
  if (attribute.is_mapping_identity()) {
    if (attribute.size() < points) malformed("an attribute has fewer values than points");
    return;
  }
  if (attribute.indices_map_size() < points) malformed("an attribute does not map every point");
  for (std::uint32_t p = 0; p < points; ++p)
    if (attribute.mapped_index(draco::PointIndex(p)).value() >= attribute.size())
      malformed("an attribute maps a point to a missing value");
}

const draco::PointAttribute* named_generic(const draco::PointCloud& cloud, const char* name) {
  const int id = cloud.GetAttributeIdByMetadataEntry("name", name);
  return id >= 0 && id < cloud.num_attributes() ? cloud.attribute(id) : nullptr;
}

template <class T, int N>
std::array<T, N> value_at(const draco::PointAttribute& attribute, draco::PointIndex point) {
  std::array<T, N> value{};
  if (!attribute.ConvertValue<T>(attribute.mapped_index(point), N, value.data()))
    malformed("an attribute value cannot be converted");
  return value;
}

void normalize(Vector3& n) {
  const double length = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  if (length > 0)
    for (double& x : n) x /= length;
}

// Our vertices are the position values; other per-point values are gathered
// onto the vertex of their point.
template <class T, int N>
std::vector<std::array<T, N>> per_vertex(const draco::PointCloud& cloud,
                                         const draco::PointAttribute& position,
                                         const draco::PointAttribute& attribute) {
  check_mapping(cloud, attribute);
  std::vector<std::array<T, N>> values(position.size());
  for (std::uint32_t p = 0; p < cloud.num_points(); ++p) {
    const draco::PointIndex point(p);
    values[position.mapped_index(point).value()] = value_at<T, N>(attribute, point);
  }
  return values;
}

void read_faces(const draco::Mesh& mesh, const draco::PointAttribute& position,
                const draco::PointAttribute* face_label, PolygonMesh& out) {
  out.face_vertices.reserve(3 * std::size_t(mesh.num_faces()));
  out.face_start.reserve(std::size_t(mesh.num_faces()) + 1);
  for (std::uint32_t f = 0; f < mesh.num_faces(); ++f) {
    const draco::Mesh::Face& face = mesh.face(draco::FaceIndex(f));
    Index corners[3];
    for (int k = 0; k < 3; ++k) {
      if (face[k].value() >= mesh.num_points()) malformed("a face uses a missing point");
      corners[k] = Index(position.mapped_index(face[k]).value());
    }
    out.add_face(corners, 3);
    // All corners of a face carry its label; the first one is read.
    if (face_label) out.face_labels.push_back(value_at<std::int32_t, 1>(*face_label, face[0])[0]);
  }
}

Geometry to_geometry(const draco::PointCloud& cloud, const draco::Mesh* mesh) {
  const draco::PointAttribute* position = cloud.GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (!position) malformed("there are no positions");
  check_mapping(cloud, *position);
  if (position->size() > std::size_t(std::numeric_limits<Index>::max()))
    malformed("there are too many vertices");

  Geometry geometry;
  geometry.source_format = Format::Draco;
  PolygonMesh& out = geometry.surface;
  out.positions.resize(position->size());
  for (std::size_t v = 0; v < position->size(); ++v)
    if (!position->ConvertValue<double>(draco::AttributeValueIndex(std::uint32_t(v)), 3,
                                        out.positions[v].data()))
      malformed("positions cannot be converted");

  if (const auto* normal = cloud.GetNamedAttribute(draco::GeometryAttribute::NORMAL)) {
    out.vertex_normals = per_vertex<double, 3>(cloud, *position, *normal);
    // The kd-tree point cloud coder quantizes normals per component, off unit length.
    for (Vector3& n : out.vertex_normals) normalize(n);
  }
  if (const auto* label = named_generic(cloud, kVertexLabel))
    for (const auto& value : per_vertex<std::int32_t, 1>(cloud, *position, *label))
      out.vertex_labels.push_back(value[0]);
  if (mesh) {
    const draco::PointAttribute* face_label = named_generic(cloud, kFaceLabel);
    if (face_label) check_mapping(cloud, *face_label);
    read_faces(*mesh, *position, face_label, out);
  }
  return geometry;
}

Geometry decode(std::string_view bytes) {
  check_declared_sizes(bytes);
  draco::DecoderBuffer buffer;
  buffer.Init(bytes.data(), bytes.size());
  const auto type = draco::Decoder::GetEncodedGeometryType(&buffer);
  if (!type.ok()) malformed(type.status().error_msg_string());
  draco::Decoder decoder;
  if (type.value() == draco::TRIANGULAR_MESH) {
    auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
    if (!decoded.ok()) malformed(decoded.status().error_msg_string());
    const std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
    return to_geometry(*mesh, mesh.get());
  }
  if (type.value() == draco::POINT_CLOUD) {
    auto decoded = decoder.DecodePointCloudFromBuffer(&buffer);
    if (!decoded.ok()) malformed(decoded.status().error_msg_string());
    const std::unique_ptr<draco::PointCloud> cloud = std::move(decoded).value();
    return to_geometry(*cloud, nullptr);
  }
  malformed("unknown geometry type");
}

}  // namespace

std::string encode_draco(const PolygonMesh& mesh, const WriteOptions& options) {
  check_options(options);
  topology::check_indices(mesh);
  check_sizes(mesh);
  draco::Encoder encoder;
  configure(encoder, options);
  draco::EncoderBuffer buffer;
  const draco::Status status = mesh.face_count() == 0 ? encode_points(mesh, encoder, buffer)
                                                      : encode_triangles(mesh, encoder, buffer);
  if (!status.ok()) throw std::runtime_error("Draco encoding failed: " + status.error_msg_string());
  return std::string(buffer.data(), buffer.size());
}

Geometry decode_draco(std::string_view bytes) {
  // Hostile sizes surface as allocation failures or library exceptions.
  try {
    return decode(bytes);
  } catch (const InputError&) {
    throw;
  } catch (const std::bad_alloc&) {
    malformed("it declares more data than can be allocated");
  } catch (const std::exception& e) {
    malformed(e.what());
  }
}

}  // namespace varimesh
