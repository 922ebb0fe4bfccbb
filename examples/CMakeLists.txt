# examples/: programs that use what cotrain produces, built with the project (binaries in
# build/bin). They depend on LibTorch and nlohmann-json only, no library of the project, so that
# they show what a user's own program needs (docs/using-policies.md).
add_executable(load_policy load_policy.cc)
target_link_libraries(load_policy PRIVATE ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json
                      cotrain_warnings)
