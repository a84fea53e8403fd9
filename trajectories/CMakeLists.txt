# Reference paths, the Frenet frame and contour/lag error estimation (paper Sec. 3.1, Eqs. 28-37, 56-57).
file(GLOB ccs_trajectories_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT ccs_trajectories_sources)
  return()  # folder still empty while it is being written
endif()
add_library(ccs_trajectories STATIC ${ccs_trajectories_sources})
target_include_directories(ccs_trajectories PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ccs_trajectories PUBLIC Eigen3::Eigen ccs_fmt ccs_support)
