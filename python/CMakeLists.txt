# The Python module ccsynth: python/ccsynth/__init__.py (the user-facing functions) over the
# compiled extension ccsynth._ccsynth (ccsynth_module.cpp, pybind11). Built into
# build/python/ccsynth/, importable with PYTHONPATH=build/python.
# NO_EXTRAS: no link-time optimization (minutes of serial LTRANS on 2 cores for no measured gain).
pybind11_add_module(_ccsynth MODULE NO_EXTRAS ccsynth_module.cpp)
target_link_libraries(_ccsynth PRIVATE ccs_reports)
target_compile_definitions(_ccsynth PRIVATE CCS_VERSION="${PROJECT_VERSION}")
set(ccs_python_dir ${CMAKE_CURRENT_BINARY_DIR}/ccsynth)
set_target_properties(_ccsynth PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${ccs_python_dir})
# The pure-Python part beside the extension, copied at build time (edits show up on rebuild).
add_custom_command(
  OUTPUT ${ccs_python_dir}/__init__.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${ccs_python_dir}
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/ccsynth/__init__.py
          ${ccs_python_dir}/__init__.py
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ccsynth/__init__.py)
add_custom_target(ccsynth_python ALL DEPENDS ${ccs_python_dir}/__init__.py)
add_dependencies(_ccsynth ccsynth_python)
