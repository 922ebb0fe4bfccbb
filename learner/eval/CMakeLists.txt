# learner/eval/: evaluation during training, used by `cotrain train-local` and the
# cotrain-learner process.
add_library(cotrain_periodic_eval STATIC periodic_evaluator.cc)
target_link_libraries(cotrain_periodic_eval PUBLIC cotrain_learner cotrain_nn PRIVATE cotrain_warnings)
target_precompile_headers(cotrain_periodic_eval REUSE_FROM cotrain_nn)
