// libFuzzer target: what `synthesize --check` runs on a spec, on arbitrary bytes: the loader,
// then the spec-only design checks (ccs::validate_design_inputs). The same contract as
// fuzz_spec_loader.cpp: InputError or NumericalError for bad input, anything else escaping (or a
// crash, a sanitizer report, a leak, a hang) is a bug.
#include <cstddef>
#include <cstdint>
#include <string>

#include "plant_models/errors.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const ccs::SpecFile spec = ccs::parse_spec(text, "fuzz.toml");
    ccs::validate_design_inputs(spec);
  } catch (const ccs::InputError&) {
  } catch (const ccs::NumericalError&) {
  }
  return 0;
}
