# varimeshd: knows HTTP, storage and the registry of job kinds; no geometry.
add_library(varimesh_server STATIC
  auth.cpp config.cpp http_server.cpp job_manager.cpp log.cpp metrics.cpp problem.cpp store.cpp)
target_include_directories(varimesh_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(varimesh_server PUBLIC varimesh_jobs varimesh_proto Boost::headers Boost::program_options
  SQLite::SQLite3 OpenSSL::Crypto Threads::Threads)
target_compile_definitions(varimesh_server PUBLIC BOOST_ASIO_NO_DEPRECATED)

add_executable(varimeshd main.cpp)
target_link_libraries(varimeshd PRIVATE varimesh_server)
install(TARGETS varimeshd RUNTIME DESTINATION bin)
