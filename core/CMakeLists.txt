# varimesh_core: geometry only, no HTTP. One folder per algorithm.
file(GLOB VARIMESH_CORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/common/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/mesh/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/inspect/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/approximate/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/reconstruct/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/tetmesh/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/quadrangulate/*.cpp)
add_library(varimesh_core STATIC ${VARIMESH_CORE_SOURCES})
target_include_directories(varimesh_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(varimesh_core SYSTEM PRIVATE ${DRACO_INCLUDE_DIRS} ${SPECTRA_INCLUDE_DIR} ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(varimesh_core
  PUBLIC nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE CGAL::CGAL Eigen3::Eigen draco::draco TBB::tbb ${CHOLMOD_LIBRARY})

# Job kinds: the bridge from the service's registry to core algorithms.
file(GLOB VARIMESH_JOBS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/jobs/*.cpp)
add_library(varimesh_jobs STATIC ${VARIMESH_JOBS_SOURCES})
target_link_libraries(varimesh_jobs PUBLIC varimesh_core varimesh_proto)
