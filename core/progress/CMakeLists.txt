# Trainee progress in SQLite through Qt SQL (headless: Qt Core and Sql only).
find_package(Qt6 6.4 REQUIRED COMPONENTS Core Sql)
tee_module(progress
  SOURCES progress_db.cpp
  LINKS tee_curriculum Qt6::Core Qt6::Sql)
