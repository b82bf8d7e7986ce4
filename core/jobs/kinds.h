#pragma once
// The job kinds varimesh registers, one file each.
#include "jobs/registry.h"

namespace varimesh::jobs {

JobKind inspect_kind();
JobKind approximate_kind();
JobKind reconstruct_kind();
JobKind tetmesh_kind();
JobKind quadrangulate_kind();
JobKind wait_kind();

}  // namespace varimesh::jobs
