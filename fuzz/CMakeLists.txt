# libFuzzer targets (CCS_BUILD_FUZZERS=ON, clang): the spec loader, and what `synthesize --check`
# runs on a spec. scripts/fuzz.sh builds them in build-fuzz/ with CCS_SANITIZE=ON and runs them.

# toml++'s implementation is compiled into ccs_specs (specs/toml_impl.cpp), so the fuzz build
# instruments the TOML parser too, where most of the input's bytes go.

foreach(target fuzz_spec_loader fuzz_spec_check)
  add_executable(${target} ${target}.cpp)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)  # libFuzzer's main()
endforeach()
target_link_libraries(fuzz_spec_loader PRIVATE ccs_specs)
target_link_libraries(fuzz_spec_check PRIVATE ccs_synthesis)
