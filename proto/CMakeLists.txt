# varimesh_proto: the wire contract compiled in, so the server and the client
# validate against the very same documents.
file(GLOB PROTO_SCHEMAS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/schemas/*.json)
set(EMBEDDED ${CMAKE_CURRENT_BINARY_DIR}/embedded_documents.cpp)
add_custom_command(
  OUTPUT ${EMBEDDED}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${EMBEDDED} -DOPENAPI=${CMAKE_CURRENT_SOURCE_DIR}/openapi.yaml
          -DSCHEMA_DIR=${CMAKE_CURRENT_SOURCE_DIR}/schemas -P ${CMAKE_CURRENT_SOURCE_DIR}/embed.cmake
  DEPENDS ${PROTO_SCHEMAS} ${CMAKE_CURRENT_SOURCE_DIR}/openapi.yaml ${CMAKE_CURRENT_SOURCE_DIR}/embed.cmake
  COMMENT "Embedding proto/ documents")
add_library(varimesh_proto STATIC cpp/schema.cpp cpp/documents.cpp ${EMBEDDED})
target_include_directories(varimesh_proto PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp)
target_link_libraries(varimesh_proto PUBLIC nlohmann_json::nlohmann_json)
