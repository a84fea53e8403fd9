// libFuzzer target: the spec loader, ccs::parse_spec, on arbitrary bytes. Rejecting bad input
// with ccs::InputError (or ccs::NumericalError, for a value a numerical check refuses) is the
// contract; any other exception escaping, a crash, a sanitizer report, a leak or a hang is a bug.
// Built by CCS_BUILD_FUZZERS=ON with clang; run by scripts/fuzz.sh.
#include <cstddef>
#include <cstdint>
#include <string>

#include "plant_models/errors.h"
#include "specs/spec_file.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const ccs::SpecFile spec = ccs::parse_spec(text, "fuzz.toml");
    (void)spec;
  } catch (const ccs::InputError&) {
  } catch (const ccs::NumericalError&) {
  }
  return 0;
}
