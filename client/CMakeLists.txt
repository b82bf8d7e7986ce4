# The HTTP client is a library so the integration tests can speak raw HTTP with it.
add_library(varimesh_http_client STATIC http_client.cpp)
target_include_directories(varimesh_http_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(varimesh_http_client PUBLIC Boost::headers Threads::Threads)

# varimesh: the command-line client. Decodes Draco results locally through core/mesh.
add_executable(varimesh main.cpp)
target_link_libraries(varimesh PRIVATE varimesh_http_client varimesh_proto varimesh_core)
install(TARGETS varimesh RUNTIME DESTINATION bin)
