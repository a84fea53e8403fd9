# The linear program for the convex weights lambda (COIN-OR Clp).
file(GLOB ccs_lp_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT ccs_lp_sources)
  return()  # folder still empty while it is being written
endif()
add_library(ccs_lp STATIC ${ccs_lp_sources})
target_include_directories(ccs_lp PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ccs_lp PUBLIC Eigen3::Eigen ccs_fmt PRIVATE ccs_clp)
