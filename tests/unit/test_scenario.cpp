// Scenario loading is strict: unknown keys, wrong types and impossible values name the file,
// line and key.
#include <gtest/gtest.h>

#include "core/sim/scenario.h"
#include "core/util/error.h"

using namespace trocar;

namespace {
std::string errorOf(const std::string& yaml, const std::vector<std::string>& overrides = {}) {
  try {
    parseScenario(yaml, "test.yaml", overrides);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(Scenario, BuiltinsLoadAndDiffer) {
  for (const std::string& n : builtinScenarioNames()) {
    const Scenario s = loadScenario(n);
    EXPECT_EQ(s.name, n);
    EXPECT_FALSE(s.description.empty()) << n;
  }
  EXPECT_EQ(loadScenario("oblique").scope.type, "oblique30");
  EXPECT_EQ(loadScenario("occlusion").disturbances.occlusions.size(), 1u);
  EXPECT_GT(loadScenario("breathing").disturbances.breathing_amplitude_m, 0.001);
  EXPECT_EQ(loadScenario("sweep").camera.width, 1920);
  EXPECT_EQ(loadScenario("sweep").imu.rate_hz, 220.0);
}

TEST(Scenario, UnknownKeyNamesLineAndPath) {
  const std::string e = errorOf("name: x\ncamera:\n  width: 640\n  hieght: 480\n");
  EXPECT_NE(e.find("test.yaml:4"), std::string::npos) << e;
  EXPECT_NE(e.find("camera.hieght"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown key"), std::string::npos) << e;
}

TEST(Scenario, WrongTypeAndImpossibleValues) {
  std::string e = errorOf("camera:\n  width: wide\n");
  EXPECT_NE(e.find("test.yaml:2: camera.width"), std::string::npos) << e;
  e = errorOf("camera:\n  rate_hz: -5\n");
  EXPECT_NE(e.find("test.yaml:2: camera.rate_hz"), std::string::npos) << e;
  e = errorOf("scope:\n  type: fisheye\n");
  EXPECT_NE(e.find("scope.type"), std::string::npos) << e;
  e = errorOf("disturbances:\n  smoke:\n    - {start_s: 1, duration_s: 1, density: 3}\n");
  EXPECT_NE(e.find("disturbances.smoke"), std::string::npos) << e;
  e = errorOf("camera: [1, 2]\n");
  EXPECT_NE(e.find("expected a map"), std::string::npos) << e;
  e = errorOf("camera:\n  distortion: [1, 2]\n");
  EXPECT_NE(e.find("list of 5"), std::string::npos) << e;
  e = errorOf("camera: {width: 640\n");
  EXPECT_NE(e.find("test.yaml:"), std::string::npos) << e;
}

TEST(Scenario, OverridesApplyInOrderAndAreChecked) {
  const Scenario s =
      parseScenario("name: x\n", "t.yaml",
                    {"camera.width=640", "seed=7", "disturbances.occlusions=[{start_s: 1}]"});
  EXPECT_EQ(s.camera.width, 640);
  EXPECT_EQ(s.seed, 7u);
  ASSERT_EQ(s.disturbances.occlusions.size(), 1u);
  EXPECT_EQ(s.disturbances.occlusions[0].start_s, 1.0);
  std::string e = errorOf("name: x\n", {"camera.widht=640"});
  EXPECT_NE(e.find("--set camera.widht=640"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown key"), std::string::npos) << e;
  e = errorOf("name: x\n", {"camera.width=7"});
  EXPECT_NE(e.find("--set camera.width=7"), std::string::npos) << e;
  e = errorOf("name: x\n", {"nonsense"});
  EXPECT_NE(e.find("key.path=value"), std::string::npos) << e;
}

TEST(Scenario, UnknownScenarioListsTheBuiltins) {
  try {
    loadScenario("no-such-scenario");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("sweep"), std::string::npos);
  }
}

TEST(Scenario, ResolvedYamlRoundTrips) {
  const Scenario a = loadScenario("fast-lateral");
  const Scenario b = parseScenario(scenarioToYaml(a), "resolved");
  EXPECT_EQ(scenarioToYaml(a), scenarioToYaml(b));
  EXPECT_EQ(b.motion.pivot_y_deg.ramps.size(), 2u);
}
