# Continuous-time algebraic Riccati equation and LQR sample controllers.
file(GLOB ccs_lqr_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT ccs_lqr_sources)
  return()  # folder still empty while it is being written
endif()
add_library(ccs_lqr STATIC ${ccs_lqr_sources})
target_include_directories(ccs_lqr PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ccs_lqr PUBLIC ccs_plant_models PRIVATE ccs_slicot)
