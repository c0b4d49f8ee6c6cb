if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/test_replay.cpp)
  tee_test(test_replay SOURCE test_replay.cpp LINKS tee_rl_data)
endif()
tee_test(test_crl SOURCE test_crl.cpp LINKS tee_rl)
