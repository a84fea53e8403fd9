# Command-line programs.
if(NOT EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/synthesize.cpp)
  return()
endif()
# The shipped default spec is compiled in, so `synthesize` with no argument runs the paper's case.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/examples/mmt_3pprs_generated.toml)
file(READ ${PROJECT_SOURCE_DIR}/examples/mmt_3pprs_generated.toml CCS_DEFAULT_SPEC_TEXT)
configure_file(embedded_spec.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/embedded_spec.cpp @ONLY)
add_executable(synthesize synthesize.cpp ${CMAKE_CURRENT_BINARY_DIR}/embedded_spec.cpp)
target_link_libraries(synthesize PRIVATE ccs_reports CLI11::CLI11)
target_compile_definitions(synthesize PRIVATE CCS_VERSION="${PROJECT_VERSION}"
                                              CCS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/pkm_model.cpp)
  add_executable(pkm-model pkm_model.cpp)
  target_link_libraries(pkm-model PRIVATE ccs_specs ccs_plant_models CLI11::CLI11 nlohmann_json::nlohmann_json)
endif()
