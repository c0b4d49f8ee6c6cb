tee_module(eval
  SOURCES evaluator.cpp evaluator_tables.cpp eval_config.cpp goal_confidence.cpp goal_reach.cpp guidance_choice.cpp trainer_guidance.cpp guidance_forecast.cpp
    expert_table.cpp
  LINKS tee_env tee_curriculum opencv_imgcodecs)
