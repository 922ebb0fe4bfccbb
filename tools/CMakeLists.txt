# tools/: the `cotrain` command, wiring the libraries; no logic of its own beyond formatting.
add_library(cotrain_tools STATIC trace.cc commands.cc registrations.cc)
target_link_libraries(cotrain_tools PUBLIC cotrain_policy CLI11::CLI11 nlohmann_json::nlohmann_json
                      PRIVATE cotrain_warnings)
target_sources(cotrain_tools PRIVATE bench_rollout_command.cc)  # service: bench rollout
# PPO: train-local, export, bench learner, ts:/ckpt: policies.
target_sources(cotrain_tools PRIVATE train_local_command.cc export_command.cc
               bench_learner_command.cc)
# The shared in-process training loop and `cotrain exploit`.
target_sources(cotrain_tools PRIVATE train_loop.cc exploit_command.cc)
target_link_libraries(cotrain_tools PUBLIC cotrain_training_driver cotrain_sampler)
# Learner ranks: bench allreduce.
target_sources(cotrain_tools PRIVATE bench_allreduce_command.cc)
target_link_libraries(cotrain_tools PUBLIC cotrain_learner_group)
target_precompile_headers(cotrain_tools REUSE_FROM cotrain_nn)

add_executable(cotrain cotrain_main.cc)
target_link_libraries(cotrain PRIVATE cotrain_tools spdlog::spdlog cotrain_warnings)
