tee_test(test_video SOURCE test_video.cpp LINKS tee_video tee_curriculum)
