# The distributed service: the learner's edge over real gRPC (torch-free), the learner with two
# in-process actors, and the binaries end to end.
cotrain_test(service_edge_test SOURCES edge_test.cc LIBS cotrain_learner_service)

if(TARGET cotrain_learner_server AND TARGET cotrain_actor_client)
  cotrain_test(service_run_test COMPUTE SOURCES run_test.cc LIBS cotrain_learner_server cotrain_actor_client)
  add_dependencies(service_run_test cotrain-learner cotrain-actor)
endif()

# Kill -9 and --resume of the learner binary with running actors; bounded memory and
# actor backpressure with a throttled learner and 8 actors.
if(TARGET cotrain-learner AND TARGET cotrain-actor)
  cotrain_test(service_resume_test SOURCES resume_test.cc
               LIBS cotrain_config nlohmann_json::nlohmann_json)
  add_dependencies(service_resume_test cotrain-learner cotrain-actor cotrain)
  cotrain_test(service_bounded_test SOURCES bounded_test.cc LIBS cotrain_config)
  add_dependencies(service_bounded_test cotrain-learner cotrain-actor)
  target_include_directories(service_resume_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_include_directories(service_bounded_test PRIVATE ${PROJECT_SOURCE_DIR})
  # Two learner ranks (--world-size 2) with an actor each; one killed mid-run, then --resume.
  cotrain_test(service_ranks_test HOST_PORTS SOURCES ranks_test.cc LIBS cotrain_config cotrain_learner_group)
  add_dependencies(service_ranks_test cotrain-learner cotrain-actor)
  target_include_directories(service_ranks_test PRIVATE ${PROJECT_SOURCE_DIR})
endif()

# Transport security (TLS, token, listen rule, health port) and the stop grace period. Certificates
# are made at test time by scripts/make_certs.sh. The health client uses its own copy of the
# standard health proto (Debian's gRPC does not install the generated code).
add_library(cotrain_test_health_proto STATIC health/health.proto)
protobuf_generate(TARGET cotrain_test_health_proto LANGUAGE cpp
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET cotrain_test_health_proto LANGUAGE grpc
                  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(cotrain_test_health_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(cotrain_test_health_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
cotrain_test(service_auth_test SOURCES auth_test.cc
             LIBS cotrain_learner_service cotrain_test_health_proto)

if(TARGET cotrain_learner_server AND TARGET cotrain_actor_client)
  cotrain_test(service_secure_run_test COMPUTE SOURCES secure_run_test.cc
               LIBS cotrain_learner_server cotrain_actor_client)
  add_dependencies(service_secure_run_test cotrain-learner cotrain-actor)
endif()
