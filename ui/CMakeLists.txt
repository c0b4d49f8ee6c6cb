find_package(Qt6 6.4 REQUIRED COMPONENTS Widgets Concurrent)
find_package(X11 REQUIRED)
# The trainer's state without widgets (no display needed): the window's panels paint it.
add_library(tee_trainer_controller STATIC trainer_controller.cpp trainer_controller_task.cpp)
target_include_directories(tee_trainer_controller PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/core)
target_link_libraries(tee_trainer_controller PUBLIC tee_env tee_eval tee_curriculum tee_rl tee_progress Qt6::Core PRIVATE tee_warnings)
add_library(tee_ui STATIC image_convert.cpp sector_view.cpp guidance_view.cpp anatomy_view.cpp x_display.cpp import_dialog.cpp
  curriculum_panel.cpp trainer_window.cpp trainer_layout.cpp trainer_guidance_panel.cpp trainer_session.cpp trainer_curriculum.cpp
  trainer_goals.cpp ui_state.cpp trainer_cine.cpp ecg_strip.cpp trainer_imaging.cpp mmode_strip.cpp trainer_measure.cpp)
target_include_directories(tee_ui PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/core)
target_link_libraries(tee_ui PUBLIC tee_trainer_controller tee_env tee_eval tee_curriculum tee_rl tee_progress tee_report tee_video Qt6::Widgets Qt6::Concurrent
  # VTK rendering for the 3D view only: core modules never link it (docs/ARCHITECTURE.md §1).
  PRIVATE VTK::RenderingCore VTK::RenderingOpenGL2 VTK::FiltersCore VTK::FiltersSources X11::X11 tee_warnings)
target_compile_definitions(tee_ui PUBLIC QT_NO_KEYWORDS)
set_target_properties(tee_ui PROPERTIES AUTOMOC ON)
