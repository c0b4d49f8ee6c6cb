tee_module(env
  SOURCES patient_bank.cpp patient_rotation.cpp navigation_env.cpp env_config.cpp vector_env.cpp
  LINKS tee_usim tee_views)
