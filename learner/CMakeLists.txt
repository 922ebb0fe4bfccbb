# learner/: the PPO learning library (this folder) and the cotrain-learner process (server/).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/server/CMakeLists.txt)
  add_subdirectory(server)
endif()
