# Command-line programs.
if(NOT EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/synthesize.cpp)
  return()
endif()
# The shipped default spec is compiled in, so `synthesize` with no argument runs the paper's case.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/examples/mmt_3pprs_generated.toml)
file(READ ${PROJECT_SOURCE_DIR}/examples/mmt_3pprs_generated.toml CCS_DEFAULT_SPEC_TEXT)
configure_file(embedded_spec.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/embedded_spec.cpp @ONLY)
add_executable(synthesize synthesize.cpp mpi_runtime.cpp ${CMAKE_CURRENT_BINARY_DIR}/embedded_spec.cpp)
target_link_libraries(synthesize PRIVATE ccs_reports CLI11::CLI11 ${CMAKE_DL_LIBS})
ccs_static_runtime_programs(synthesize)

# The MPI transport of `mpirun -n K synthesize --campaign N`, loaded by synthesize only under a
# launcher (apps/mpi_runtime.h), so that a plain run links and starts no MPI.
add_library(ccs_mpi MODULE mpi_plugin.cpp)
target_link_libraries(ccs_mpi PRIVATE MPI::MPI_C)
# The C API only: mpi.h would otherwise pull in Open MPI's C++ bindings (libmpi_cxx).
target_compile_definitions(ccs_mpi PRIVATE OMPI_SKIP_MPICXX=1 MPICH_SKIP_MPICXX=1)
# No C++ runtime in the plugin (synthesize has its own, static): no exceptions, no RTTI, and the
# linker drops libstdc++ when nothing uses it.
target_compile_options(ccs_mpi PRIVATE -fno-exceptions -fno-rtti)
target_link_options(ccs_mpi PRIVATE -Wl,--as-needed)
set_target_properties(ccs_mpi PROPERTIES PREFIX "lib" OUTPUT_NAME "ccs_mpi")
add_dependencies(synthesize ccs_mpi)
target_compile_definitions(synthesize PRIVATE CCS_VERSION="${PROJECT_VERSION}"
                                              CCS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/pkm_model.cpp)
  add_executable(pkm-model pkm_model.cpp)
  target_link_libraries(pkm-model PRIVATE ccs_specs ccs_plant_models ccs_cross_check CLI11::CLI11 nlohmann_json::nlohmann_json)
endif()
