# learner/: the PPO learning library (this folder) and the cotrain-learner process (server/).
add_library(cotrain_learner STATIC ppo.cc co_trainer.cc agent_updates.cc checkpoint.cc metrics.cc
            opponent_pool.cc learning_health.cc fused_ppo.cc)
target_link_libraries(cotrain_learner PUBLIC cotrain_nn cotrain_metrics PRIVATE nlohmann_json::nlohmann_json
                      cotrain_warnings)
target_precompile_headers(cotrain_learner REUSE_FROM cotrain_nn)

add_subdirectory(eval)

# Collectives among data-parallel learner ranks: Gloo's ring all-reduce with the rendezvous on
# LibTorch's c10d::TCPStore (learner/gloo_group.h).
add_library(cotrain_learner_group STATIC gloo_group.cc)
target_link_libraries(cotrain_learner_group PUBLIC cotrain_nn gloo PRIVATE cotrain_warnings)

# The one training loop (fragments from any BatchSource -> update, metrics, checkpoints, export),
# shared by `cotrain train-local` and the cotrain-learner process.
add_library(cotrain_training_driver STATIC training_driver.cc)
target_link_libraries(cotrain_training_driver PUBLIC cotrain_learner cotrain_periodic_eval
                      PRIVATE cotrain_warnings)
target_precompile_headers(cotrain_training_driver REUSE_FROM cotrain_nn)
add_subdirectory(server)
