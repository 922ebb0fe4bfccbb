# The distributed service: the learner's edge over real gRPC (torch-free), the learner with two
# in-process actors, and the binaries end to end.
cotrain_test(service_edge_test SOURCES edge_test.cc LIBS cotrain_learner_service)

if(TARGET cotrain_learner_server AND TARGET cotrain_actor_client)
  cotrain_test(service_run_test SOURCES run_test.cc LIBS cotrain_learner_server cotrain_actor_client)
  add_dependencies(service_run_test cotrain-learner cotrain-actor)
endif()

# Issue 7: kill -9 and --resume of the learner binary with running actors; bounded memory and
# actor backpressure with a throttled learner and 8 actors.
if(TARGET cotrain-learner AND TARGET cotrain-actor)
  cotrain_test(service_resume_test SOURCES resume_test.cc
               LIBS cotrain_config nlohmann_json::nlohmann_json)
  add_dependencies(service_resume_test cotrain-learner cotrain-actor cotrain)
  cotrain_test(service_bounded_test SOURCES bounded_test.cc LIBS cotrain_config)
  add_dependencies(service_bounded_test cotrain-learner cotrain-actor)
  target_include_directories(service_resume_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_include_directories(service_bounded_test PRIVATE ${PROJECT_SOURCE_DIR})
endif()
