tee_module(training
  SOURCES curriculum.cpp attempt_metrics.cpp
  LINKS tee_views)
