# actor/: the Sampler library (this folder) and the cotrain-actor process (client/).
add_library(cotrain_sampler STATIC sampler.cc)
target_link_libraries(cotrain_sampler PUBLIC cotrain_nn PRIVATE cotrain_warnings)
target_precompile_headers(cotrain_sampler REUSE_FROM cotrain_nn)

add_subdirectory(client)
