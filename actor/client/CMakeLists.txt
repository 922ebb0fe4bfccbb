# actor/client/: the cotrain-actor process: connect, sample with the Sampler, stream, apply weights.
add_library(cotrain_actor_client STATIC actor_client.cc learner_connection.cc session_stream.cc)
target_link_libraries(cotrain_actor_client PUBLIC cotrain_sampler cotrain_wire cotrain_metrics
                      spdlog::spdlog
                      PRIVATE cotrain_warnings)

add_executable(cotrain-actor main.cc)
target_link_libraries(cotrain-actor PRIVATE cotrain_actor_client CLI11::CLI11 cotrain_warnings)
