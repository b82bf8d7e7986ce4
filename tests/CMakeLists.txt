include(GoogleTest)

# Small generated fixtures (cube, torus, open cylinder, non-manifold fan, ...)
add_library(varimesh_fixtures STATIC fixtures/shapes.cpp)
target_include_directories(varimesh_fixtures PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(varimesh_fixtures PUBLIC varimesh_core)

# Where the shared public models live (tests skip those cases when absent).
get_filename_component(VARIMESH_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)

# One executable per unit-test file.
file(GLOB UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/test_*.cpp)
foreach(source ${UNIT_TESTS})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE varimesh_fixtures varimesh_server GTest::gtest_main Eigen3::Eigen)
  target_compile_definitions(${name} PRIVATE VARIMESH_SHARED_DATA="${VARIMESH_SHARED_DATA}"
                                           VARIMESH_EXAMPLES="${PROJECT_SOURCE_DIR}/docs/examples")
  # I/O, wire-contract, mesh-checking and algorithm tests also run in the
  # sanitizer build (it found a heap overrun in reconstruct's normals and
  # freed-memory reads in approximate that the release tests ran past).
  # One label each (gtest_discover_tests flattens lists); ctest -L matches by regex.
  set(labels unit)
  if(name MATCHES "^test_(mesh_io|draco|proto|mesh_validate|mesh_statistics|approximate|quadrangulate|reconstruct|tetmesh|tetmesh_optimize)$")
    set(labels unit-sanitize)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${labels}")
endforeach()

if(TARGET varimeshd AND TARGET varimesh)
  add_subdirectory(integration)
endif()
