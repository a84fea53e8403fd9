# The deployable control law: feedback linearization (Eq. 39) + contour/lag control (Eqs. 41-43),
# orientation PD, axial PD, discrete K* state (paper Sec. 3.2).
file(GLOB ccs_control_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT ccs_control_sources)
  return()  # folder still empty while it is being written
endif()
add_library(ccs_control STATIC ${ccs_control_sources})
target_include_directories(ccs_control PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ccs_control PUBLIC ccs_plant_models ccs_trajectories PRIVATE ccs_support)
