#pragma once
// What every `trocar study` subcommand does first: one simulated sequence with exact ground
// truth in --out, and each variant's replay evaluated against it.
#include <string>

#include "core/eval/metrics.h"
#include "core/odometry/odometry.h"
#include "core/odometry/replay.h"
#include "core/sim/scenario.h"
#include "tools/trocar/args.h"

namespace trocar::cli {

struct StudySetup {
  Scenario scenario;
  OdometryOptions base;  ///< --config's odometry options (defaults without)
  std::string out, sequence;
};

/// Reads --scenario/--set/--seconds/... and --config, simulates into <out>/sequence.
StudySetup prepareStudy(const Args& a, const std::string& kind);

/// Replays the study's sequence with `o` into <out>/<name>.tum and evaluates it; the plots of
/// that run go to <out>/<name>/ when `plots`.
EvalResult runStudyVariant(const StudySetup& s, const OdometryOptions& o, const std::string& name,
                           bool plots, ReplaySummary* summary = nullptr);

int studyResiduals(int argc, char** argv);
int studyGamma(int argc, char** argv);

}  // namespace trocar::cli
