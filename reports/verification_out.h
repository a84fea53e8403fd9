#pragma once
// Internal: the report's "Nonlinear verification" section and its figures.

#include <string>
#include <vector>

#include "specs/spec_file.h"
#include "synthesis/verify.h"

namespace ccs::reports_detail {

/// The Markdown section (starting with "## Nonlinear verification"); `figures` are the file
/// names written by write_verification_figures(), embedded where they belong.
[[nodiscard]] std::string verification_section(const SpecFile& spec, const VerificationReport& v,
                                               const std::vector<std::string>& figures);

/// Writes the verification figures (paper Figs. 6-11, as far as the runs exist) into
/// `directory` and returns their file names. @throws NumericalError if PLplot fails.
[[nodiscard]] std::vector<std::string> write_verification_figures(const VerificationReport& v,
                                                                  const std::string& directory);

/// The campaign's Markdown section ("### Monte-Carlo campaign"): the distributions, the pass
/// rate, outcomes, quantiles, worst draws, near-singular draws and sensitivity; `figures` as
/// written by write_campaign_figures().
[[nodiscard]] std::string campaign_section(const SpecFile& spec, const CampaignResult& c,
                                           const std::vector<std::string>& figures);

/// campaign_histogram.svg (the max true contour and lag errors of the completed draws, with
/// the limits) and campaign_sensitivity.svg (the contour error against the two quantities of
/// largest |rank correlation|). Returns the names written. @throws NumericalError from PLplot.
[[nodiscard]] std::vector<std::string> write_campaign_figures(const SpecFile& spec,
                                                              const CampaignResult& c,
                                                              const std::string& directory);

}  // namespace ccs::reports_detail
