# The instructor's PDF report (Qt Gui's text document and PDF writer; headless).
find_package(Qt6 6.4 REQUIRED COMPONENTS Gui)
tee_module(report
  SOURCES instructor_report.cpp
  LINKS tee_progress tee_env Qt6::Gui)
