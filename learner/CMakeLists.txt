# learner/: the PPO learning library (this folder) and the cotrain-learner process (server/).
add_library(cotrain_learner STATIC ppo.cc co_trainer.cc metrics.cc
            opponent_pool.cc learning_health.cc fused_ppo.cc)
target_link_libraries(cotrain_learner PUBLIC cotrain_nn PRIVATE nlohmann_json::nlohmann_json
                      cotrain_warnings)
target_precompile_headers(cotrain_learner REUSE_FROM cotrain_nn)

add_subdirectory(eval)
add_subdirectory(server)
