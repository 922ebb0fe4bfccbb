cotrain_test(nn_test SOURCES nn_test.cc LIBS cotrain_learner cotrain_sampler)
target_precompile_headers(nn_test REUSE_FROM cotrain_nn)
