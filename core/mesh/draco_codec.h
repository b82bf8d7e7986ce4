#pragma once
// Draco compression of triangle meshes and point clouds. Labels travel as
// generic integer attributes, so a client can recover partitions exactly.
#include <string>
#include <string_view>

#include "mesh/io.h"

namespace varimesh {

// Faces of degree > 3 are fan-triangulated; face labels become a per-face
// attribute named "face_label", vertex labels "vertex_label".
std::string encode_draco(const PolygonMesh& mesh, const WriteOptions& options = {});

// Throws InputError("malformed_draco") for data Draco cannot decode.
Geometry decode_draco(std::string_view bytes);

}  // namespace varimesh
