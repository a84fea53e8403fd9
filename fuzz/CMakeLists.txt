# libFuzzer targets (CCS_BUILD_FUZZERS=ON, clang): the spec loader, and what `synthesize --check`
# runs on a spec. scripts/fuzz.sh builds them in build-fuzz/ with CCS_SANITIZE=ON and runs them.

# Debian's toml++ is a shared library without coverage or sanitizer instrumentation: linked
# as is, the fuzzer would be blind inside the TOML parser, where most of the input's bytes go.
# So its implementation (the same headers, the same configuration macros) is compiled into
# each target; an executable's definitions take precedence over libtomlplusplus.so's.
add_library(ccs_fuzz_toml OBJECT toml_impl.cpp)
target_link_libraries(ccs_fuzz_toml PRIVATE tomlplusplus::tomlplusplus)

foreach(target fuzz_spec_loader fuzz_spec_check)
  add_executable(${target} ${target}.cpp $<TARGET_OBJECTS:ccs_fuzz_toml>)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)  # libFuzzer's main()
endforeach()
target_link_libraries(fuzz_spec_loader PRIVATE ccs_specs)
target_link_libraries(fuzz_spec_check PRIVATE ccs_synthesis)
