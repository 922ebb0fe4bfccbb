cotrain_test(nn_test COMPUTE SOURCES nn_test.cc compute_threads_test.cc LIBS cotrain_learner cotrain_sampler)
target_precompile_headers(nn_test REUSE_FROM cotrain_nn)
# Run by compute_threads_test as a child process, so that it sees a process of its own.
add_executable(compute_threads_probe compute_threads_probe.cc)
target_link_libraries(compute_threads_probe PRIVATE cotrain_learner cotrain_sampler cotrain_warnings)
add_dependencies(nn_test compute_threads_probe)
