# proto/: the wire protocol, cotrain.v1, and the plain conversions between its messages and the
# torch-free types of common/rollout (no logic beyond copying).
add_library(cotrain_proto STATIC cotrain/v1/learner.proto)
protobuf_generate(TARGET cotrain_proto LANGUAGE cpp
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET cotrain_proto LANGUAGE grpc
                  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(cotrain_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR}
                           ${Protobuf_INCLUDE_DIRS})
target_link_libraries(cotrain_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

find_package(OpenSSL REQUIRED)  # PEM parsing in wire/security.cc (gRPC itself uses the same OpenSSL)
add_library(cotrain_wire STATIC wire/convert.cc wire/security.cc)
target_link_libraries(cotrain_wire PUBLIC cotrain_proto cotrain_env
                      PRIVATE OpenSSL::Crypto spdlog::spdlog cotrain_warnings)
