#pragma once
// Draco compression of triangle meshes and point clouds. Labels travel as
// generic integer attributes, so a client can recover partitions exactly.
#include <string>
#include <string_view>

#include "mesh/io.h"

namespace varimesh {

// Faces of degree > 3 are fan-triangulated; face labels become a per-face
// attribute named "face_label", vertex labels "vertex_label". A mesh with no
// faces is written as a Draco point cloud.
//
// Draco may reorder vertices and faces. Compression level 0 without face
// labels uses the sequential coder, which keeps everything in order. Otherwise
// edgebreaker is used: it drops unused vertices and degenerate triangles, and
// gives a non-manifold or inconsistently oriented vertex one copy per fan.
// Face labels are stored as an INT32 point attribute constant over each face,
// with label borders coded as attribute seams, so no vertex is duplicated for them.
// Throws InputError("invalid_parameter") for options out of range.
std::string encode_draco(const PolygonMesh& mesh, const WriteOptions& options = {});

// Vertices are Draco's position values; faces, normals and labels are read
// through the points that map to them. Normals are returned at unit length.
// Throws InputError("malformed_draco") for data Draco cannot decode.
Geometry decode_draco(std::string_view bytes);

}  // namespace varimesh
