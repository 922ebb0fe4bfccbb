# Issue 9: the opponent pool (learner/opponent_pool.h) and its wiring into Sampler and CoTrainer.
cotrain_test(pool_test SOURCES opponent_pool_test.cc pool_training_test.cc
             LIBS cotrain_learner cotrain_sampler)
target_precompile_headers(pool_test REUSE_FROM cotrain_nn)
