# Integration tests: start varimeshd on an ephemeral loopback port with a
# temporary data directory and drive it through the varimesh CLI and raw HTTP.
add_executable(test_service test_service.cpp daemon.cpp)
target_link_libraries(test_service PRIVATE varimesh_fixtures varimesh_http_client varimesh_server GTest::gtest_main)
target_compile_definitions(test_service PRIVATE
  VARIMESHD_PATH="$<TARGET_FILE:varimeshd>"
  VARIMESH_CLI_PATH="$<TARGET_FILE:varimesh>"
  VARIMESH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_service varimeshd varimesh)
gtest_discover_tests(test_service DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration-sanitize TIMEOUT 300)
