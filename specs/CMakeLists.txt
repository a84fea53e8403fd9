# Spec-file schema and loading, and the convex closed-loop measures.
file(GLOB ccs_specs_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT ccs_specs_sources)
  return()  # folder still empty while it is being written
endif()
add_library(ccs_specs STATIC ${ccs_specs_sources})
target_include_directories(ccs_specs PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ccs_specs PUBLIC ccs_plant_models ccs_trajectories ccs_toml PRIVATE ccs_slicot)
# The double-double product's FMA kernel must not fuse other products (double_double.cpp).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/double_double.cpp PROPERTIES
  COMPILE_OPTIONS -ffp-contract=off)
