# Frozen agents (Sampler + CoTrainer).
cotrain_test(frozen_test COMPUTE SOURCES frozen_agent_test.cc frozen_config_test.cc LIBS cotrain_learner cotrain_sampler)
target_precompile_headers(frozen_test REUSE_FROM cotrain_nn)
