# Markdown report, design.json, gain export (JSON and C header) and figures.
file(GLOB ccs_reports_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT ccs_reports_sources)
  return()  # folder still empty while it is being written
endif()
add_library(ccs_reports STATIC ${ccs_reports_sources})
target_include_directories(ccs_reports PUBLIC ${PROJECT_SOURCE_DIR})
# PLplot: its headers only; the library is loaded on first use (plplot_api.h), not linked.
target_include_directories(ccs_reports PRIVATE ${PLPLOT_INCLUDE_DIRS})
target_compile_options(ccs_reports PRIVATE ${PLPLOT_CFLAGS_OTHER})
get_filename_component(ccs_plplot_dir "${CCS_PLPLOT_LIBRARY}" DIRECTORY)
target_compile_definitions(ccs_reports PRIVATE CCS_PLPLOT_SONAME="${CCS_PLPLOT_SONAME}"
                                               CCS_PLPLOT_PATH="${ccs_plplot_dir}/${CCS_PLPLOT_SONAME}")
target_link_libraries(ccs_reports PUBLIC ccs_synthesis nlohmann_json::nlohmann_json
                      PRIVATE ccs_nettle ${CMAKE_DL_LIBS})
