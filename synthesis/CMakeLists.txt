# The design pipeline: samples, spec evaluation, LP, K* recovery and its exact check.
file(GLOB ccs_synthesis_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT ccs_synthesis_sources)
  return()  # folder still empty while it is being written
endif()
add_library(ccs_synthesis STATIC ${ccs_synthesis_sources})
target_include_directories(ccs_synthesis PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ccs_synthesis PUBLIC ccs_specs ccs_lqr ccs_lp ccs_verification ccs_plant_models)
# NLopt: the derivative-free searches of generated samples (sample_generation.cpp).
target_link_libraries(ccs_synthesis PRIVATE NLopt::nlopt)
