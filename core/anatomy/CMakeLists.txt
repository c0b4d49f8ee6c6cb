tee_module(anatomy
  SOURCES tissue_table.cpp centreline.cpp landmarks.cpp patient.cpp phantom_generator.cpp
          nifti_io.cpp cohort.cpp segmentation_import.cpp segmentation_derive.cpp segmentation_export.cpp dicom_io.cpp
          cardiac_cycle.cpp heart_motion.cpp heart_motion_geometry.cpp heart_motion_valves.cpp
  LINKS tee_common)
target_link_libraries(tee_anatomy PRIVATE
  VTK::CommonCore VTK::CommonDataModel VTK::CommonExecutionModel VTK::FiltersCore VTK::ImagingGeneral VTK::IOImage ZLIB::ZLIB gdcmMSFF)
