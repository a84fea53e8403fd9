# Markdown report, design.json, gain export (JSON and C header) and figures.
file(GLOB ccs_reports_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT ccs_reports_sources)
  return()  # folder still empty while it is being written
endif()
add_library(ccs_reports STATIC ${ccs_reports_sources})
target_include_directories(ccs_reports PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ccs_reports PUBLIC ccs_synthesis nlohmann_json::nlohmann_json PRIVATE PkgConfig::PLPLOT ccs_nettle)
