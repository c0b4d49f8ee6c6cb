tee_module(views
  SOURCES view_catalogue.cpp view_planner.cpp
  LINKS tee_probe)
