# State-space models, the generalized (error) plants and the 3-PPRS machine model.
file(GLOB ccs_plant_models_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT ccs_plant_models_sources)
  return()  # folder still empty while it is being written
endif()
add_library(ccs_plant_models STATIC ${ccs_plant_models_sources})
target_include_directories(ccs_plant_models PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ccs_plant_models PUBLIC Eigen3::Eigen ccs_fmt PRIVATE ccs_slicot ccs_support)
# XERBLA is the project's (lapack_errors.cpp, it throws InternalError): in every executable
# that links this library, requested before any archive is searched, so that the linker takes it
# from here and never pulls LAPACK's own (which ends the process with Fortran STOP, status 0).
# The same for _gfortran_concat_string (fortran_strings.cpp: the one Fortran runtime routine the
# solvers call, without libgfortran.a's printf hooks).
target_link_options(ccs_plant_models INTERFACE
  "$<$<STREQUAL:$<TARGET_PROPERTY:TYPE>,EXECUTABLE>:LINKER:--undefined=xerbla_>"
  "$<$<STREQUAL:$<TARGET_PROPERTY:TYPE>,EXECUTABLE>:LINKER:--undefined=_gfortran_concat_string>")
