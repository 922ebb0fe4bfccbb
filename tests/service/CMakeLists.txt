# The distributed service: the learner's edge over real gRPC (torch-free), the learner with two
# in-process actors, and the binaries end to end.
cotrain_test(service_edge_test SOURCES edge_test.cc LIBS cotrain_learner_service)

if(TARGET cotrain_learner_server AND TARGET cotrain_actor_client)
  cotrain_test(service_run_test SOURCES run_test.cc LIBS cotrain_learner_server cotrain_actor_client)
  add_dependencies(service_run_test cotrain-learner cotrain-actor)
endif()
