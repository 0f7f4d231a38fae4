// The commands a person runs when setting up a rig's boards, as a separate process against the
// look-alikes: `trocar imu-probe` over BLE (BlueZ look-alike on a private bus, which the child
// finds through DBUS_SYSTEM_BUS_ADDRESS) and USB (a pty), and `trocar devices` listing them.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "core/rt/clock.h"
#include "drivers/metamotion/board_emulator.h"
#include "tests/lookalike/bluez_lookalike.h"
#include "tests/lookalike/private_bus.h"
#include "tests/lookalike/pty_board.h"
#include "tests/unit/run_command.h"

namespace trocar {
namespace {

const std::string kBin = TROCAR_BIN_DIR;

using Result = trocar::CommandResult;
Result run(const std::string& cmd) { return trocar::runCommand(cmd); }

// A number (or the first of a [x, y, z] list) after "key": in a JSON object.
double number(const std::string& json, const std::string& key) {
  const size_t at = json.find("\"" + key + "\":");
  if (at == std::string::npos) return NAN;
  size_t i = at + key.size() + 3;
  while (i < json.size() && (json[i] == ' ' || json[i] == '[')) ++i;
  return std::atof(json.c_str() + i);
}

// A board at rest: the gyroscope shows its bias, the accelerometer gravity, the field is steady.
class RestingFeed final : public BoardFeed {
 public:
  explicit RestingFeed(int64_t epoch) : epoch_(epoch) {}
  void between(int64_t t0, int64_t t1, std::vector<BoardFeedSample>* out) override {
    constexpr int64_t kPeriod = 5'000'000;
    for (int64_t k = std::max<int64_t>(0, (t0 - epoch_ + kPeriod - 1) / kPeriod);
         epoch_ + k * kPeriod < t1; ++k) {
      BoardFeedSample s;
      s.t_ns = epoch_ + k * kPeriod;
      s.gyro[0] = 0.5 * M_PI / 180;
      s.gyro[1] = -0.3 * M_PI / 180;
      s.gyro[2] = 0.2 * M_PI / 180;
      s.accel[2] = 9.81;
      out->push_back(s);
      if (k % 8 == 0) {
        BoardFeedSample m;
        m.kind = BoardFeedSample::Kind::kMag;
        m.t_ns = s.t_ns;
        m.mag[0] = 20.0;
        m.mag[2] = -40.0;
        out->push_back(m);
      }
    }
  }

 private:
  int64_t epoch_;
};

std::shared_ptr<MetaWearBoardEmulator> restingBoard(const std::string& model, DeliverySpec d) {
  EmulatedBoardSpec spec;
  spec.model_number = model;
  spec.mac = "C8:4B:00:00:00:01";
  return std::make_shared<MetaWearBoardEmulator>(
      spec, std::make_shared<RestingFeed>(monotonicNs()), d);
}

void expectProbe(const Result& r, const std::string& model) {
  ASSERT_EQ(r.code, 0) << r.out;
  const size_t brace = r.out.find('{');
  ASSERT_NE(brace, std::string::npos) << r.out;
  const std::string j = r.out.substr(brace);
  EXPECT_NE(j.find("\"model\": \"" + model + "\""), std::string::npos) << j;
  EXPECT_NEAR(number(j, "gyro_hz"), 200.0, 2.0) << j;
  EXPECT_NEAR(number(j, "accel_hz"), 200.0, 5.0) << j;
  EXPECT_NEAR(number(j, "mag_hz"), 25.0, 1.0) << j;
  EXPECT_EQ(number(j, "lost"), 0.0) << j;
  EXPECT_LE(number(j, "jitter_ms_p99"), 1.0) << j;
  EXPECT_GT(number(j, "jitter_raw_ms_p99"), number(j, "jitter_ms_p99")) << j;
  EXPECT_NEAR(number(j, "gyro_mean_dps"), 0.5, 0.05) << j;  // the bias, at 1000 °/s range
  const size_t acc = j.find("\"accel_mean\":");
  EXPECT_NEAR(number(j.substr(acc), "accel_mean") , 0.0, 0.01) << j;
  EXPECT_NEAR(number(j, "mag_mean_ut"), 20.0, 0.1) << j;
}

TEST(ImuProbe, OverBleReportsTheBoardAtRest) {
  if (!PrivateBus::available()) GTEST_SKIP() << "dbus-daemon is not installed";
  PrivateBus bus;
  ASSERT_TRUE(bus.ok()) << bus.error();
  BluezLookalike bluez;
  LookalikeDeviceSpec d;
  DeliverySpec ble;
  ble.stall_per_s = 0.5;
  d.peripheral = restingBoard("5", ble);
  bluez.addDevice(d);
  const Result r = run(kBin + "/trocar imu-probe --ble c8:4b:00:00:00:01 --seconds 3 --json");
  expectProbe(r, "MetaMotion R/RL");
  std::printf("%s", r.out.c_str());
  const Result text = run(kBin + "/trocar imu-probe --ble C8:4B:00:00:00:01 --seconds 1");
  EXPECT_EQ(text.code, 0) << text.out;
  EXPECT_NE(text.out.find("stamp jitter p99"), std::string::npos) << text.out;
  std::printf("%s", text.out.c_str());
  // And `trocar devices` lists it (BlueZ knows it).
  const Result dev = run(kBin + "/trocar devices --emulated --json");
  EXPECT_NE(dev.out.find("\"address\": \"C8:4B:00:00:00:01\""), std::string::npos) << dev.out;
}

TEST(ImuProbe, ABoardThatCannotBeReachedIsOneLineAndExitTwo) {
  if (!PrivateBus::available()) GTEST_SKIP() << "dbus-daemon is not installed";
  PrivateBus bus;
  ASSERT_TRUE(bus.ok()) << bus.error();
  {
    // Nothing owns org.bluez on this bus: BlueZ is not running.
    const Result r = run(kBin + "/trocar imu-probe --ble C8:4B:00:00:00:09 --seconds 1");
    EXPECT_EQ(r.code, 2) << r.out;
    EXPECT_NE(r.out.find("BlueZ is not running"), std::string::npos) << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  }
  BluezLookalike bluez;  // BlueZ runs, but no such board answers a scan
  const Result r =
      run(kBin + "/trocar imu-probe --ble C8:4B:00:00:00:09 --seconds 1 --scan-seconds 1");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("C8:4B:00:00:00:09"), std::string::npos) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  const Result usb = run(kBin + "/trocar imu-probe --usb /nonexistent/ttyACM7 --seconds 1");
  EXPECT_EQ(usb.code, 2) << usb.out;
  EXPECT_EQ(std::count(usb.out.begin(), usb.out.end(), '\n'), 1) << usb.out;
}

TEST(ImuProbe, OverUsbReportsTheMetaMotionS) {
  DeliverySpec usb;
  usb.interval_ns = 0;
  PtyBoard pty(restingBoard("8", usb));
  const Result r = run(kBin + "/trocar imu-probe --usb " + pty.path() + " --seconds 2 --json");
  expectProbe(r, "MetaMotion S");
  std::printf("%s", r.out.c_str());
}

}  // namespace
}  // namespace trocar
