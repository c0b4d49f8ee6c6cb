tee_module(training
  SOURCES curriculum.cpp attempt_metrics.cpp expert_path.cpp
  LINKS tee_views)
