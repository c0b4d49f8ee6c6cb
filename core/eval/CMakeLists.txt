tee_module(eval
  SOURCES evaluator.cpp
  LINKS tee_env opencv_imgcodecs)
