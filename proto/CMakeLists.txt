add_library(varimesh_proto INTERFACE)
