# common/: the environment, configuration, policies. Each sub-folder is one library.
add_library(cotrain_util STATIC util/status.cc util/atomic_file.cc
            util/host_port.cc
            util/cpu_affinity.cc)
target_include_directories(cotrain_util PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(cotrain_util PUBLIC Threads::Threads PRIVATE cotrain_warnings)

# util/metrics_exporter: Prometheus metrics through Debian's prometheus-cpp (its registry and text
# exposition; its Exposer, on civetweb, serves them). A library of its own so that only the
# processes that serve metrics link civetweb.
add_library(cotrain_metrics STATIC util/metrics_exporter.cc)
target_link_libraries(cotrain_metrics PUBLIC cotrain_util prometheus-cpp::core
                      PRIVATE prometheus-cpp::pull civetweb::civetweb-cpp spdlog::spdlog cotrain_warnings)
target_compile_definitions(cotrain_metrics PRIVATE COTRAIN_VERSION="${PROJECT_VERSION}")

# configs/default.yaml compiled in: the defaults of every binary run without --config
# (config/default_config.h). CMake reconfigures when the file changes.
file(READ ${PROJECT_SOURCE_DIR}/configs/default.yaml COTRAIN_DEFAULT_YAML)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             ${PROJECT_SOURCE_DIR}/configs/default.yaml)
configure_file(config/default_config.cc.in ${CMAKE_CURRENT_BINARY_DIR}/config/default_config.cc
               @ONLY)
add_library(cotrain_config STATIC config/config.cc config/components.cc config/ppo_config.cc
            config/service_config.cc config/frozen_config.cc
            ${CMAKE_CURRENT_BINARY_DIR}/config/default_config.cc)
target_link_libraries(cotrain_config PUBLIC cotrain_util yaml-cpp PRIVATE cotrain_warnings)

add_library(cotrain_env STATIC env/ekf.cc env/tracking_env.cc env/vector_env.cc)
target_link_libraries(cotrain_env PUBLIC cotrain_config Eigen3::Eigen PRIVATE cotrain_warnings)

add_library(cotrain_policy STATIC policy/policy.cc policy/evaluate.cc)
target_link_libraries(cotrain_policy PUBLIC cotrain_env PRIVATE cotrain_warnings)

# The checkpoint layout without LibTorch (marker, scan, state.json, config.yaml): also built with
# clang for the checkpoint fuzzer, which cannot compile LibTorch's headers (tests/fuzz).
add_library(cotrain_checkpoint_layout STATIC nn/checkpoint_layout.cc)
target_link_libraries(cotrain_checkpoint_layout PUBLIC cotrain_env
                      PRIVATE nlohmann_json::nlohmann_json cotrain_warnings)

# nn/: actor-critic modules, weights, TorchScript export, trained policies (LibTorch).
add_library(cotrain_nn STATIC nn/models.cc nn/weights.cc nn/export.cc nn/checkpoint_files.cc
            nn/torch_policy.cc nn/frozen_policy.cc nn/compute_threads.cc nn/fast_math.cc
            nn/blas.cc)
target_link_libraries(cotrain_nn PUBLIC cotrain_policy cotrain_checkpoint_layout ${TORCH_LIBRARIES}
                      ${CMAKE_DL_LIBS}
                      PRIVATE nlohmann_json::nlohmann_json cotrain_warnings)
# LibTorch headers are heavy: one precompiled header, reused by the learner, actor and tests.
target_precompile_headers(cotrain_nn PRIVATE <torch/torch.h> <torch/script.h>)
