tee_module(probe
  SOURCES probe_state.cpp kinematics.cpp expert.cpp
  LINKS tee_anatomy)
