# actor/: the Sampler library (this folder) and the cotrain-actor process (client/).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/client/CMakeLists.txt)
  add_subdirectory(client)
endif()
