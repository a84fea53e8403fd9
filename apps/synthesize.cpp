// synthesize SPEC: from a design spec file to a verified convex-combination controller.
//
// Exit codes (documented in the README and --help):
//   0  a design (K*) meets every spec, by exact evaluation, its sampled loop at the servo rate
//      is stable, and it passes the [verification] (if the spec has one)
//   1  otherwise (no design meets the specs, K* too fast for the servo, verification failed or
//      refused); the report is still written and says why
//   2  bad input (spec file, arguments); nothing is written
//   3  numerical failure (a solver result failed its own check) or an internal error; nothing is
//      written

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "plant_models/errors.h"
#include "reports/reports.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"
#include "synthesis/verify.h"

#include <dlfcn.h>
#include <unistd.h>
#include <chrono>
#include <optional>

extern const char* const
    kEmbeddedDefaultSpec;  // examples/mmt_3pprs_generated.toml, embedded at build time

namespace {

constexpr int kExitMeets = 0;
constexpr int kExitUnmet = 1;
constexpr int kExitBadInput = 2;
constexpr int kExitNumerical = 3;

namespace fs = std::filesystem;

// SPEC must be a file: a folder would otherwise be read as an empty spec and reported as a
// missing [design] table, and a FIFO or device could block or never end. A path that does not
// exist is left to the loader, which names it ("cannot open").
void check_spec_path(const std::string& path) {
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) return;
  if (fs::is_directory(st))
    throw ccs::InputError(fmt::format("{}: is a directory, not a spec file", path));
  if (!fs::is_regular_file(st))
    throw ccs::InputError(fmt::format("{}: is not a regular file (a spec file is expected)", path));
}

// The output folder: -o, else [outputs].directory, else out/<design name>. Only the last comes
// from a name rather than a path the user typed, so only it must stay a folder inside out/: a
// name like ".." or "a/../.." would otherwise write (and replace an earlier design's files)
// in the working directory or above it. The file system root is refused for every source.
std::string output_directory(const ccs::SpecFile& spec, const std::string& out_dir) {
  if (!out_dir.empty()) return out_dir;
  if (!spec.output_directory.empty()) return spec.output_directory;
  const std::string dir = "out/" + spec.design_name;
  const fs::path normal = fs::path(dir).lexically_normal();  // "out/.." -> "."
  const fs::path rel = normal.lexically_relative("out");
  const bool inside =
      !normal.is_absolute() && !rel.empty() && *rel.begin() != "." && *rel.begin() != "..";
  if (!inside)
    throw ccs::InputError(fmt::format(
        "{}: the design name '{}' gives the output folder '{}', which resolves to '{}', not a "
        "folder inside out/; rename the design or choose the folder with -o DIR",
        spec.path, spec.design_name, dir, normal.string()));
  return dir;
}

}  // namespace

namespace {

// When the system BLAS (a Debian alternative) is OpenBLAS, its thread pool's idle threads spin
// in sched_yield and doubled the CPU time of a design (measured in review: 118 ms CPU on a 70 ms
// wall, 64 ms with OPENBLAS_NUM_THREADS=1); the matrices here are far too small for threads.
// Looked up at run time, so no BLAS is linked for it; the reference BLAS has no such symbol.
// --json: an error as the summary a script reads (the message also went to stderr).
void print_json_error(int code, const char* what) {
  std::printf("%s\n", nlohmann::json{{"exit_code", code}, {"error", what}}.dump(2).c_str());
}

void use_one_blas_thread() {
  using SetThreads = void (*)(int);
  if (void* f = dlsym(RTLD_DEFAULT, "openblas_set_num_threads")) reinterpret_cast<SetThreads>(f)(1);
}

}  // namespace

int main(int argc, char** argv) {
  use_one_blas_thread();
  CLI::App app{
      "synthesize: convex-combination controller synthesis (Le, Mills, Benhabib, Robotica).\n"
      "Reads a TOML design spec, builds the generalized plant, the sample controllers, the six\n"
      "(or any) convex closed-loop specs, solves the LP for the convex weights lambda, recovers\n"
      "K* through the R parameterization, checks it exactly and writes report.md, design.json,\n"
      "gains.json and gains.h.\n\n"
      "Exit codes: 0 K* meets every spec (and passes the [verification], if any); 1 no design\n"
      "meets them or the nonlinear verification fails (report still written);\n"
      "2 bad input (nothing written); 3 numerical failure (nothing written).",
      "synthesize"};
  std::string spec_path;
  std::string out_dir;
  bool check_only = false, quiet = false, version = false, no_verify = false;
  bool progress = false, json_summary = false;
  app.add_option(
      "SPEC", spec_path,
      "design spec file (TOML); without it the embedded default examples/mmt_3pprs_generated.toml");
  app.add_option("-o,--output", out_dir,
                 "output folder (default: [outputs].directory, else out/<design name>)");
  app.add_flag("--check", check_only, "validate the spec file and exit (0 valid, 2 invalid)");
  app.add_flag("--quiet", quiet, "print nothing but errors");
  app.add_flag("--progress", progress,
               "report progress on stderr even when it is not a terminal (plain lines, every 5 "
               "%, for logs); on a terminal it is shown anyway; nothing with --quiet");
  app.add_flag("--json", json_summary,
               "print a JSON summary (verdict, exit code, lambda, verification, output paths) on "
               "stdout instead of the text lines; errors too, as {\"exit_code\", \"error\"}");
  app.add_flag("--no-verify", no_verify,
               "skip the nonlinear verification even if the spec has [verification]");
  app.add_flag("--version", version, "print the version and exit");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : kExitBadInput;
  }
  if (version) {
    std::printf("synthesize %s\n", CCS_VERSION);
    return 0;
  }
  try {
    if (!spec_path.empty()) check_spec_path(spec_path);
    const ccs::SpecFile spec =
        spec_path.empty()
            ? ccs::parse_spec(kEmbeddedDefaultSpec, "examples/mmt_3pprs_generated.toml (embedded)")
            : ccs::load_spec_file(spec_path);
    // Checked before the design runs, so that a bad folder fails at once and writes nothing.
    const std::string directory = output_directory(spec, out_dir);
    ccs::check_output_directory(directory);
    // Every error that depends only on the spec (LQR weights, ill-posed or non-finite loops, H2
    // on a map with feedthrough, the verification budget) is found here, located, so that
    // --check refuses what the design would refuse.
    ccs::validate_design_inputs(spec);
    if (check_only) {
      if (!quiet) std::printf("%s: valid spec '%s'\n", spec.path.c_str(), spec.design_name.c_str());
      return 0;
    }
    // Progress on stderr, for the searches of the design and for the verification: on a
    // terminal one line redrawn at most every 0.1 s; with --progress elsewhere (a log), a
    // plain line at every 5 % and at the end; nothing with --quiet.
    const bool terminal = !quiet && ::isatty(2);
    const bool show = terminal || (progress && !quiet);
    const auto progress_line = [show, terminal](const char* stage) {
      const auto t0 = std::chrono::steady_clock::now();
      return [show, terminal, stage, t0, last = -1.0, last_step = -1, last_f = 0.0](
                 double f, const std::string& what) mutable {
        if (!show) return;
        if (f < last_f) last_step = -1;  // a new phase (the structured search after generation)
        last_f = f;
        const double s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (terminal) {
          if (f < 1.0 && s - last < 0.1) return;
          last = s;
          std::fprintf(stderr, "\r%s: %3.0f %% %-44s (%.1f s)", stage, 100.0 * f, what.c_str(), s);
          if (f >= 1.0) std::fprintf(stderr, "\n");
          return;
        }
        const int step = f >= 1.0 ? 20 : static_cast<int>(20.0 * f);
        if (step <= last_step) return;
        last_step = step;
        std::fprintf(stderr, "%s: %3.0f %% %s (%.1f s)\n", stage, 100.0 * f, what.c_str(), s);
        std::fflush(stderr);
      };
    };
    const bool searches = spec.generation.enabled || spec.structured.enabled;
    const ccs::DesignResult result = ccs::run_design(
        spec, searches && show ? ccs::ProgressFn(progress_line("design")) : ccs::ProgressFn());
    if (searches && terminal) std::fprintf(stderr, "\n");
    std::optional<ccs::VerificationReport> verification;
    if (spec.verification && !no_verify)
      verification = ccs::verify_design(spec, result, progress_line("verification"));
    ccs::OutputOptions options;
    options.directory = directory;
    options.figures = spec.figures;
    options.tool_version = CCS_VERSION;
    std::string cmd = "synthesize";
    for (int i = 1; i < argc; ++i) cmd += std::string(" ") + argv[i];
    options.command_line = cmd;
    const ccs::WrittenOutputs written =
        ccs::write_design_outputs(spec, result, options, verification ? &*verification : nullptr);
    const bool verified = !verification || verification->passed;
    const int code = result.meets_all && verified ? kExitMeets : kExitUnmet;
    if (json_summary) {
      nlohmann::json j;
      j["exit_code"] = code;
      j["design"] = spec.design_name;
      j["spec_file"] = spec.path;
      j["domain"] = ccs::to_string(spec.domain);
      j["meets_all"] = result.meets_all;
      j["verdict"] = result.verdict;
      nlohmann::json lambda = nlohmann::json::object();
      for (std::size_t i = 0; i < result.samples.size(); ++i)
        if (static_cast<Eigen::Index>(i) < result.combined.lambda.size())
          lambda[result.samples[i].name] = result.combined.lambda(static_cast<Eigen::Index>(i));
      j["lambda"] = std::move(lambda);
      j["verification"] = verification ? nlohmann::json{{"passed", verification->passed},
                                                        {"message", verification->message}}
                                       : nlohmann::json(nullptr);
      j["notes"] = result.notes;
      j["output_directory"] = written.directory;
      j["files"] = written.files;
      std::printf("%s\n", j.dump(2).c_str());
    } else if (!quiet) {
      std::printf("%s\n", result.verdict.c_str());
      if (verification) std::printf("verification: %s\n", verification->message.c_str());
      std::printf("report: %s/report.md\n", written.directory.c_str());
    }
    return code;
  } catch (const ccs::InputError& e) {
    std::fprintf(stderr, "synthesize: error: %s\n", e.what());
    if (json_summary) print_json_error(kExitBadInput, e.what());
    return kExitBadInput;
  } catch (const ccs::NumericalError& e) {
    std::fprintf(stderr, "synthesize: numerical failure: %s\n", e.what());
    if (json_summary) print_json_error(kExitNumerical, e.what());
    return kExitNumerical;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "synthesize: internal error: %s\n", e.what());
    if (json_summary) print_json_error(kExitNumerical, e.what());
    return kExitNumerical;
  }
}
