# Command-line programs.
if(NOT EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/synthesize.cpp)
  return()
endif()
add_executable(synthesize synthesize.cpp)
target_link_libraries(synthesize PRIVATE ccs_reports CLI11::CLI11)
target_compile_definitions(synthesize PRIVATE CCS_VERSION="${PROJECT_VERSION}"
                                              CCS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/pkm_model.cpp)
  add_executable(pkm-model pkm_model.cpp)
  target_link_libraries(pkm-model PRIVATE ccs_specs ccs_plant_models CLI11::CLI11 nlohmann_json::nlohmann_json)
endif()
