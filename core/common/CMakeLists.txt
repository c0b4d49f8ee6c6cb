tee_module(common
  SOURCES error.cpp json_util.cpp json_diff.cpp atomic_file.cpp file_lock.cpp memory.cpp resources.cpp thread_pool.cpp time_stamp.cpp
  LINKS Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(tee_common PRIVATE TEE_SOURCE_RESOURCE_DIR="${TEE_SOURCE_RESOURCE_DIR}")
