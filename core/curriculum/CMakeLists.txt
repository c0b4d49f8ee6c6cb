tee_module(curriculum
  SOURCES curriculum.cpp attempt_metrics.cpp guidance_stability.cpp custom_goals.cpp
  LINKS tee_views opencv_imgcodecs opencv_imgproc)
