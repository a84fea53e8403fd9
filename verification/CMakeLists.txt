# Sampled-data simulation of the full nonlinear 3-PPRS machine under the deployable control law
# (issue 4, items 4 and 8-9): RK4 between servo ticks, ZOH actuator forces, saturation, delay,
# encoder quantization and noise, true contour error, singularity pre-check.
file(GLOB ccs_verification_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT ccs_verification_sources)
  return()  # folder still empty while it is being written
endif()
add_library(ccs_verification STATIC ${ccs_verification_sources})
target_include_directories(ccs_verification PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ccs_verification PUBLIC ccs_control ccs_plant_models ccs_trajectories)
