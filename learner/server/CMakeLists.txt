# learner/server/: the learner's gRPC edge (validation, bounded queue, callback service; torch-free)
# and the cotrain-learner process that drives the PPO library (cotrain_learner) with it.
add_library(cotrain_learner_service STATIC validate.cc session_hub.cc service.cc log_limiter.cc)
target_link_libraries(cotrain_learner_service PUBLIC cotrain_wire cotrain_config spdlog::spdlog
                      PRIVATE cotrain_warnings)

add_library(cotrain_learner_server STATIC learner_run.cc)
target_link_libraries(cotrain_learner_server PUBLIC cotrain_learner_service cotrain_training_driver
                      cotrain_learner_group PRIVATE cotrain_warnings)

add_executable(cotrain-learner main.cc)
target_link_libraries(cotrain-learner PRIVATE cotrain_learner_server CLI11::CLI11 cotrain_warnings)
