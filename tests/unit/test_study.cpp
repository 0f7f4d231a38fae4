// trocar study residuals | gamma: the paper's weighting studies end to end on a small sequence
// (the windows' statistics themselves: WindowOptimizer.ReportsEachTypesMomentsAndItsCost...).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <string>

#include "tests/unit/run_command.h"

namespace fs = std::filesystem;
using namespace trocar;

namespace {

std::string tempPath(const std::string& name) {
  return (fs::temp_directory_path() / ("trocar-study-" + name + "-" + std::to_string(::getpid())))
      .string();
}

CommandResult trocarCli(const std::string& args) {
  return runCommand(std::string(TROCAR_BIN_DIR) + "/trocar " + args);
}

// Six seconds at 320x180: two windows of V3's keyframes with the paper's trigger of 10.
const std::string kSmall = " --seconds 6 --resolution 320x180 --seed 8 --quiet";

/// The JSON object that follows "key": in `json` (flat scan: objects here hold no strings
/// with braces).
std::string member(const std::string& json, const std::string& key) {
  const size_t at = json.find("\"" + key + "\": ");
  if (at == std::string::npos) return "";
  const size_t start = at + key.size() + 4;
  if (json[start] != '{') return json.substr(start, json.find_first_of(",}", start) - start);
  int depth = 0;
  for (size_t i = start; i < json.size(); ++i) {
    depth += json[i] == '{' ? 1 : json[i] == '}' ? -1 : 0;
    if (depth == 0) return json.substr(start, i - start + 1);
  }
  return "";
}

bool isFigure(const std::string& png) {
  const cv::Mat m = cv::imread(png);
  return m.cols == 1600 && m.rows == 900;
}

}  // namespace

TEST(Study, GammaOffSwitchesATypeOffAndEveryRunIsEvaluated) {
  const std::string out = tempPath("gamma");
  const CommandResult r = trocarCli("study gamma --values 1,0,0.4 --json --out " + out + kSmall);
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string g0 = member(r.out, "0"), g04 = member(r.out, "0.4"), g1 = member(r.out, "1");
  ASSERT_FALSE(g0.empty()) << r.out;
  ASSERT_FALSE(g04.empty()) << r.out;
  ASSERT_FALSE(g1.empty()) << r.out;
  // γ = 0: no gyroscope term, γ = 1: no reprojection term; both present in between.
  EXPECT_EQ(member(member(g0, "delta_f"), "gyroscope"), "null");
  EXPECT_EQ(member(member(g1, "delta_f"), "reprojection"), "null");
  EXPECT_NE(member(member(g04, "delta_f"), "gyroscope"), "null");
  EXPECT_NE(member(member(g04, "delta_f"), "reprojection"), "null");
  for (const std::string& g : {g0, g04, g1}) {
    EXPECT_GE(std::stoi(member(g, "solved")), 1) << g;
    EXPECT_GT(std::stoi(member(member(g, "eval"), "frames")), 300) << g;
    // The pivot term is only ever lowered by a window: it is minimised at every γ.
    EXPECT_LT(std::stod(member(member(g, "delta_f"), "pivot")), 0) << g;
  }
  EXPECT_TRUE(isFigure(out + "/gamma-errors.png"));
  EXPECT_TRUE(isFigure(out + "/gamma-cost.png"));
  EXPECT_TRUE(fs::exists(out + "/gamma-0.40.tum"));
  // The table a person reads: a row per γ, sorted.
  const CommandResult t = trocarCli("study gamma --values 0.4,0 --out " + out + kSmall);
  ASSERT_EQ(t.code, 0) << t.out;
  EXPECT_NE(t.out.find("   0.00 "), std::string::npos) << t.out;
  EXPECT_LT(t.out.find("   0.00 "), t.out.find("   0.40 ")) << t.out;
  fs::remove_all(out);
}

TEST(Study, ResidualsGiveEachTypesStatisticsAndHistograms) {
  const std::string out = tempPath("residuals");
  // V3: the trocar is known from the start, so every window has its pivot residuals.
  const CommandResult r = trocarCli("study residuals --variant V3 --json --out " + out + kSmall);
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string types = member(r.out, "types");
  const std::pair<const char*, const char*> expected[] = {{"pivot", "cm"},
                                                          {"accelerometer", "g"},
                                                          {"magnetometer", "uT"},
                                                          {"reprojection", "px"},
                                                          {"gyroscope", "rad"}};
  for (const auto& [name, unit] : expected) {
    const std::string t = member(types, name);
    ASSERT_FALSE(t.empty()) << name << ": " << r.out;
    EXPECT_EQ(member(t, "unit"), std::string("\"") + unit + "\"") << t;
    EXPECT_GT(std::stod(member(t, "n")), 0) << t;
    EXPECT_GE(std::stod(member(t, "var_before")), 0) << t;
  }
  // The odometry's tracks fit its keyframes to well under Table II's 3 px (9.38 px²). (Under
  // Table II's weights a window may fit them worse than its input: it trades pixels for the
  // pivot, docs/optimization.md; so no ordering is asserted here.)
  const std::string px = member(types, "reprojection");
  EXPECT_LT(std::stod(member(px, "var_before")), 9.3767);
  EXPECT_GT(std::stod(member(px, "robust_var_after")), 0);
  EXPECT_TRUE(isFigure(out + "/residuals.png"));
  fs::remove_all(out);
}

TEST(Study, BadOptionsExitTwoBeforeSimulating) {
  const std::string out = tempPath("bad");
  for (const std::string args :
       {"study gamma --values 0,1.5", "study gamma --values 0,,1", "study gamma --values x",
        "study gamma --variant V1", "study residuals --variant V2", "study residuals --bogus 1",
        "study nothing"}) {
    const CommandResult r = trocarCli(args + " --out " + out);
    EXPECT_EQ(r.code, 2) << args << ": " << r.out;
    EXPECT_FALSE(fs::exists(out)) << args;
  }
  const CommandResult v = trocarCli("study gamma --values 0,1.5 --out " + out);
  EXPECT_NE(v.out.find("--values: '1.5'"), std::string::npos) << v.out;
  EXPECT_EQ(trocarCli("study --help").code, 0);
  EXPECT_EQ(trocarCli("study gamma --help").code, 0);
}
