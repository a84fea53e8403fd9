# One Catch2 executable per source folder (tests mirror the source layout); each TEST_CASE
# is registered with CTest so that failures are reported one property at a time.
include(Catch)
add_library(ccs_catch_main STATIC catch_main.cpp)
target_link_libraries(ccs_catch_main PUBLIC Catch2::Catch2)

set(ccs_test_deps_plant_models ccs_plant_models ccs_specs ccs_lqr)
set(ccs_test_deps_lqr ccs_lqr)
set(ccs_test_deps_specs ccs_specs ccs_lqr quadmath)
set(ccs_test_deps_lp ccs_lp)
set(ccs_test_deps_synthesis ccs_synthesis)
set(ccs_test_deps_reports ccs_reports)
set(ccs_test_deps_apps ccs_reports nlohmann_json::nlohmann_json)
set(ccs_test_deps_trajectories ccs_trajectories)
set(ccs_test_deps_control ccs_control)
set(ccs_test_deps_verification ccs_verification)
set(ccs_test_deps_cross_check ccs_cross_check ccs_specs)
set(ccs_test_deps_support ccs_support)

foreach(folder support plant_models lqr specs lp synthesis reports apps trajectories control verification cross_check)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cpp)
  if(sources)
    add_executable(test_${folder} ${sources})
    target_link_libraries(test_${folder} PRIVATE ccs_catch_main ${ccs_test_deps_${folder}})
    target_compile_definitions(test_${folder} PRIVATE
      CCS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      CCS_SYNTHESIZE_EXE="$<TARGET_FILE:synthesize>"
      $<$<TARGET_EXISTS:pkm-model>:CCS_PKM_MODEL_EXE="$<TARGET_FILE_DIR:synthesize>/pkm-model">)
    if(folder STREQUAL "apps")
      add_dependencies(test_${folder} synthesize)  # end-to-end runs of the CLI
    endif()
    if(folder STREQUAL "control" OR folder STREQUAL "verification")
      # "no heap allocation per cycle" tests count global operator new calls
      target_sources(test_${folder} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/common/allocation_counter.cpp)
    endif()
    # `-w NoTests`: an entry whose name filter matches no TEST_CASE fails instead of passing
    # having run nothing. CTest splits a discovered name at ';' (it is CMake's list separator)
    # into entries that match nothing, so test names must not contain ';'.
    catch_discover_tests(test_${folder} TEST_PREFIX "${folder}: " EXTRA_ARGS -w NoTests)
  endif()
endforeach()

# The Python module (python/), with Debian's python3 and numpy: one CTest entry per unittest
# class, and the notebook-style example script (matplotlib without a display).
set(ccs_python_env "PYTHONPATH=${PROJECT_BINARY_DIR}/python" "CCS_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
                   "MPLBACKEND=Agg" "OPENBLAS_NUM_THREADS=1")
foreach(cls Measures Synthesize MachineAndSimulation)
  add_test(NAME "python: ${cls}"
           COMMAND ${Python3_EXECUTABLE} -m unittest -v test_ccsynth.${cls}
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
  # Python 3.11's unittest passes a class that holds no test ("Ran 0 tests", exit 0): CTest
  # fails it instead, as `-w NoTests` does for Catch2.
  set_tests_properties("python: ${cls}" PROPERTIES ENVIRONMENT "${ccs_python_env}"
                       FAIL_REGULAR_EXPRESSION "Ran 0 tests")
endforeach()
# The exported gains against design.json by numpy and scipy alone (the CLI's outputs).
foreach(cls TwoMassServoSampled TwoMassServoContinuous ContourMix PaperCase)
  add_test(NAME "python: exported gains of ${cls} reproduce design.json's intervals"
           COMMAND ${Python3_EXECUTABLE} -m unittest -v test_exported_gains.${cls}
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties("python: exported gains of ${cls} reproduce design.json's intervals"
                       PROPERTIES ENVIRONMENT
                       "${ccs_python_env};CCS_SYNTHESIZE_EXE=$<TARGET_FILE:synthesize>"
                       FAIL_REGULAR_EXPRESSION "Ran 0 tests")
endforeach()
add_test(NAME "python: examples/python/design_and_simulate.py runs headless"
         COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/python/design_and_simulate.py
                 --output ${CMAKE_CURRENT_BINARY_DIR}/python_example
         WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties("python: examples/python/design_and_simulate.py runs headless"
                     PROPERTIES ENVIRONMENT "${ccs_python_env}")

# The MPI campaign (issue 11): `mpirun -n 2 synthesize --campaign 7` against the one-process
# run, every output compared (apps/mpi_plugin.cpp carries the draws).
add_test(NAME "apps: mpirun -n 2 synthesize --campaign writes what the one-process run writes"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/apps/mpi_campaign.sh $<TARGET_FILE:synthesize>
                 ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/mpi_campaign ${MPIEXEC_EXECUTABLE})

# pkm-model --cross-check: the model against MuJoCo along the default path, as a report.
add_test(NAME "apps: pkm-model --cross-check reports agreement with MuJoCo on the default path"
         COMMAND $<TARGET_FILE_DIR:synthesize>/pkm-model --cross-check
                 ${PROJECT_SOURCE_DIR}/examples/mmt_3pprs_generated.toml)
set_tests_properties("apps: pkm-model --cross-check reports agreement with MuJoCo on the default path"
                     PROPERTIES PASS_REGULAR_EXPRESSION "Verdict: the two models agree")

# synthesize carries no Fortran runtime (plant_models/fortran_strings.cpp): its libquadmath part
# registers printf hooks, which put every printf of the process (PLplot's SVG output) on glibc's
# slow path. Checked on the symbol tables: no printf hook is imported, no runtime internal is
# linked. Only where the solvers are linked statically (with shared ones, libgfortran.so is
# loaded anyway).
if(CCS_STATIC_SOLVERS AND ccs_static_archives AND NOT CCS_SANITIZE)
  add_test(NAME "apps: synthesize links no Fortran runtime and registers no printf hook"
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/apps/no_fortran_runtime.sh ${CMAKE_NM}
                   $<TARGET_FILE:synthesize>)
endif()
