cotrain_test(learner_test COMPUTE SOURCES ppo_test.cc checkpoint_test.cc learning_test.cc
             value_norm_test.cc learning_health_test.cc fused_ppo_test.cc
             checkpoint_marker_test.cc help_slot_test.cc
             LIBS cotrain_learner cotrain_sampler)
target_precompile_headers(learner_test REUSE_FROM cotrain_nn)

# Learner ranks in one process: collectives, identical updates, the group's errors.
cotrain_test(learner_group_test COMPUTE HOST_PORTS SOURCES group_test.cc
             LIBS cotrain_learner cotrain_learner_group cotrain_sampler)
target_precompile_headers(learner_group_test REUSE_FROM cotrain_nn)
