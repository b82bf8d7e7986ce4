# Benchmarks against peer tools. Off by default (-DVARIMESH_BENCH=ON): the peer
# code (CGAL's VSA, its edge-collapse simplification) is heavy to compile.
add_executable(bench_approximate approximate.cpp bench_common.cpp)
target_link_libraries(bench_approximate PRIVATE varimesh_core CGAL::CGAL Eigen3::Eigen TBB::tbb)
target_compile_definitions(bench_approximate PRIVATE CGAL_EIGEN3_ENABLED)
target_compile_definitions(bench_approximate PRIVATE VARIMESH_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data")

add_executable(bench_reconstruct reconstruct.cpp bench_common.cpp)
target_link_libraries(bench_reconstruct PRIVATE varimesh_core CGAL::CGAL Eigen3::Eigen TBB::tbb)
target_compile_definitions(bench_reconstruct PRIVATE CGAL_EIGEN3_ENABLED CGAL_LINKED_WITH_TBB)
target_compile_definitions(bench_reconstruct PRIVATE VARIMESH_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data")

# CGAL Mesh_3 with features is the heaviest peer to compile (about two minutes).
add_executable(bench_tetmesh tetmesh.cpp bench_common.cpp)
target_link_libraries(bench_tetmesh PRIVATE varimesh_core CGAL::CGAL Eigen3::Eigen TBB::tbb)
target_compile_definitions(bench_tetmesh PRIVATE CGAL_EIGEN3_ENABLED)
target_compile_definitions(bench_tetmesh PRIVATE VARIMESH_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data")

# The peer, Gmsh, runs as a command (Debian `gmsh`); nothing heavy to compile.
add_executable(bench_quadrangulate quadrangulate.cpp bench_common.cpp)
target_link_libraries(bench_quadrangulate PRIVATE varimesh_core)
target_compile_definitions(bench_quadrangulate PRIVATE VARIMESH_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data")
