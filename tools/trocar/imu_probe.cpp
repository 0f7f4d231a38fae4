// trocar imu-probe: one MetaMotion board, connected, configured and streamed for a few seconds
// as trocard would, then what a person setting up a rig needs to know: model and firmware, the
// rate each sensor really delivers, lost samples, how much the arrival stamps jitter and how
// little the de-jittered ones do, and each axis' mean and spread (a board at rest shows gravity
// and the gyroscope's bias at once).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "core/rt/clock.h"
#include "core/util/error.h"
#include "drivers/metamotion/ble_link.h"
#include "drivers/metamotion/metamotion_board.h"
#include "drivers/metamotion/usb_link.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {
namespace {

constexpr const char* kUsage =
    "usage: trocar imu-probe --ble MAC_OR_NAME | --usb SERIAL_OR_PATH [--seconds N] [--rate HZ]\n"
    "                        [--mag-rate HZ] [--adapter hciN] [--scan-seconds S] [--json]\n"
    "Connects to one MetaMotion board (BLE through BlueZ, or a MetaMotion S on USB), configures\n"
    "it as trocard does (gyroscope and accelerometer at --rate, default 200 Hz; magnetometer at\n"
    "--mag-rate, default 25 Hz), streams for --seconds (default 5) and prints the model and\n"
    "firmware, each sensor's delivered rate, lost samples, the stamp jitter before and after\n"
    "de-jittering (p99 of the distance to the best regular grid, after the first second while\n"
    "the de-jittering locks) and each axis' mean and spread. A board BlueZ does not know yet is\n"
    "looked for in a scan of --scan-seconds (default 10).\n"
    "--json: one object (model, gyro_hz, accel_hz, mag_hz, lost, jitter_raw_ms_p99,\n"
    "jitter_ms_p99, gyro_mean_dps, accel_mean, mag_mean_ut, ...).\n"
    "Exit 0 when it streamed, 2 (one line) when the board cannot be reached.\n";

struct Axis3 {
  double sum[3] = {0, 0, 0}, sq[3] = {0, 0, 0};
  size_t n = 0;
  void add(const Eigen::Vector3d& v) {
    for (int i = 0; i < 3; ++i) sum[i] += v[i], sq[i] += v[i] * v[i];
    ++n;
  }
  double mean(int i) const { return n ? sum[i] / static_cast<double>(n) : 0; }
  double stddev(int i) const {
    if (n < 2) return 0;
    const double m = mean(i);
    return std::sqrt(std::max(0.0, sq[i] / static_cast<double>(n) - m * m));
  }
};

class ProbeSink final : public BoardSampleSink {
 public:
  void imu(const ImuSample& s, int64_t arrival) override {
    stamps.push_back(s.t_ns);
    arrivals.push_back(arrival);
    gyro.add(s.gyro_i * 180.0 / M_PI);
    accel.add(s.accel_i);
  }
  void mag(const MagSample& s, int64_t) override {
    mag_stamps.push_back(s.t_ns);
    field.add(s.mag_i);
  }
  std::vector<int64_t> stamps, arrivals, mag_stamps;
  Axis3 gyro, accel, field;
};

double rateHz(const std::vector<int64_t>& t) {
  if (t.size() < 2 || t.back() <= t.front()) return 0;
  return static_cast<double>(t.size() - 1) * 1e9 / static_cast<double>(t.back() - t.front());
}

// p99 of |t_i - (a + b k_i)| for the least-squares line through (k_i, t_i), k_i each sample's
// index on the board's grid (from the de-jittered stamps, so a lost sample leaves a gap).
double gridJitterP99Ms(const std::vector<int64_t>& t, const std::vector<int64_t>& grid) {
  const size_t n = t.size();
  if (n < 3) return 0;
  const double period = static_cast<double>(grid.back() - grid.front()) / static_cast<double>(n - 1);
  std::vector<double> k(n), y(n);
  double sk = 0, sy = 0, skk = 0, sky = 0;
  for (size_t i = 0; i < n; ++i) {
    k[i] = std::round(static_cast<double>(grid[i] - grid.front()) / period);
    y[i] = static_cast<double>(t[i] - t.front()) * 1e-6;  // ms
    sk += k[i], sy += y[i], skk += k[i] * k[i], sky += k[i] * y[i];
  }
  const double dn = static_cast<double>(n);
  const double b = (dn * sky - sk * sy) / (dn * skk - sk * sk), a = (sy - b * sk) / dn;
  std::vector<double> r(n);
  for (size_t i = 0; i < n; ++i) r[i] = std::abs(y[i] - (a + b * k[i]));
  std::sort(r.begin(), r.end());
  return r[static_cast<size_t>(0.99 * static_cast<double>(n - 1))];
}

std::string triple(const Axis3& a, bool spread, const char* fmt_one) {
  std::string s = "[";
  for (int i = 0; i < 3; ++i)
    s += (i ? ", " : "") + fmt::format(fmt::runtime(fmt_one), spread ? a.stddev(i) : a.mean(i));
  return s + "]";
}

std::unique_ptr<MetaWearLink> connect(const Args& a) {
  if (a.has("ble") == a.has("usb")) throw InputError("give exactly one of --ble MAC or --usb SERIAL");
  if (a.has("ble")) {
    BleLinkOptions o;
    o.address = a.get("ble");
    o.adapter = a.get("adapter");
    o.scan_timeout_ms = static_cast<int>(a.number("scan-seconds", 10.0) * 1000);
    return connectBle(o);
  }
  UsbLinkOptions o;
  o.device = a.get("usb");
  return connectUsb(o);
}


// What a probe found, for the report.
struct Probe {
  std::string link;
  BoardIdentity id;
  SessionCounters counters;
  double gyro_hz = 0, accel_hz = 0, mag_hz = 0, jitter_raw_ms = 0, jitter_ms = 0;
};

Probe summarise(const ProbeSink& sink, const SessionCounters& sc, double seconds) {
  Probe r;
  r.counters = sc;
  r.gyro_hz = rateHz(sink.stamps);
  r.accel_hz = sink.stamps.size() > 1 ? static_cast<double>(sc.accel) * r.gyro_hz /
                                            static_cast<double>(sink.stamps.size())
                                      : 0;
  r.mag_hz = rateHz(sink.mag_stamps);
  // The de-jittering locks within a second; the figures are of what follows (all of a short run).
  size_t from = 0;
  const int64_t lock = std::min<int64_t>(1'000'000'000, static_cast<int64_t>(seconds * 1e9 / 3));
  while (from < sink.stamps.size() && sink.stamps[from] - sink.stamps.front() < lock) ++from;
  const std::vector<int64_t> arrivals(sink.arrivals.begin() + static_cast<long>(from),
                                      sink.arrivals.end()),
      stamps(sink.stamps.begin() + static_cast<long>(from), sink.stamps.end());
  r.jitter_raw_ms = gridJitterP99Ms(arrivals, stamps);
  r.jitter_ms = gridJitterP99Ms(stamps, stamps);
  return r;
}

void printJson(const Probe& r, const ProbeSink& sink) {
  const SessionCounters& sc = r.counters;
  std::printf(
      "{\"link\": \"%s\", \"model\": \"%s\", \"model_number\": \"%s\", \"firmware\": \"%s\", "
      "\"gyro_hz\": %.3f, \"accel_hz\": %.3f, \"mag_hz\": %.3f, \"lost\": %llu, "
      "\"malformed\": %llu, \"unknown\": %llu, \"jitter_raw_ms_p99\": %.3f, "
      "\"jitter_ms_p99\": %.3f, \"gyro_mean_dps\": %s, \"gyro_std_dps\": %s, "
      "\"accel_mean\": %s, \"accel_std\": %s, \"mag_mean_ut\": %s, \"mag_std_ut\": %s}\n",
      r.link.c_str(), r.id.model.c_str(), r.id.model_number.c_str(), r.id.firmware.c_str(),
      r.gyro_hz, r.accel_hz, r.mag_hz, static_cast<unsigned long long>(sc.lost),
      static_cast<unsigned long long>(sc.malformed), static_cast<unsigned long long>(sc.unknown),
      r.jitter_raw_ms, r.jitter_ms, triple(sink.gyro, false, "{:.4f}").c_str(),
      triple(sink.gyro, true, "{:.4f}").c_str(), triple(sink.accel, false, "{:.4f}").c_str(),
      triple(sink.accel, true, "{:.4f}").c_str(), triple(sink.field, false, "{:.3f}").c_str(),
      triple(sink.field, true, "{:.3f}").c_str());
}

void printText(const Probe& r, const ProbeSink& sink, double seconds) {
  const SessionCounters& sc = r.counters;
  std::printf("%s: %s (model %s), firmware %s, hardware %s\n", r.link.c_str(),
              r.id.model.c_str(), r.id.model_number.c_str(), r.id.firmware.c_str(),
              r.id.hardware.c_str());
  std::printf("  rates        gyro %.2f Hz, accelerometer %.2f Hz, magnetometer %.2f Hz over %g s\n",
              r.gyro_hz, r.accel_hz, r.mag_hz, seconds);
  std::printf("  samples      %zu gyro, %llu accelerometer, %zu field; lost %llu, malformed %llu, "
              "unknown %llu\n",
              sink.stamps.size(), static_cast<unsigned long long>(sc.accel),
              sink.mag_stamps.size(), static_cast<unsigned long long>(sc.lost),
              static_cast<unsigned long long>(sc.malformed),
              static_cast<unsigned long long>(sc.unknown));
  std::printf("  stamp jitter p99 %.2f ms as they arrive, %.3f ms de-jittered\n", r.jitter_raw_ms,
              r.jitter_ms);
  std::printf("  gyro         mean %s °/s, spread %s\n", triple(sink.gyro, false, "{:+.3f}").c_str(),
              triple(sink.gyro, true, "{:.3f}").c_str());
  std::printf("  accel        mean %s m/s², spread %s (|mean| %.3f)\n",
              triple(sink.accel, false, "{:+.3f}").c_str(),
              triple(sink.accel, true, "{:.3f}").c_str(),
              std::hypot(sink.accel.mean(0), sink.accel.mean(1), sink.accel.mean(2)));
  std::printf("  field        mean %s µT, spread %s (|mean| %.1f)\n",
              triple(sink.field, false, "{:+.2f}").c_str(),
              triple(sink.field, true, "{:.2f}").c_str(),
              std::hypot(sink.field.mean(0), sink.field.mean(1), sink.field.mean(2)));
}

}  // namespace

int imuProbe(int argc, char** argv) {
  const Args a(argc, argv, 2,
               {"ble", "usb", "seconds", "rate", "mag-rate", "adapter", "scan-seconds"},
               {"json", "help"});
  if (a.has("help")) {
    std::fputs(kUsage, stdout);
    return 0;
  }
  const double seconds = a.number("seconds", 5.0);
  if (!(seconds > 0)) throw InputError("--seconds: must be positive");
  MetaMotionBoardConfig c;
  c.name = a.has("ble") ? a.get("ble") : a.get("usb");
  c.stream.gyro_hz = c.stream.accel_hz = a.number("rate", 200.0);
  c.stream.mag_hz = a.number("mag-rate", 25.0);
  MetaMotionSession session(c);
  ProbeSink sink;
  std::unique_ptr<MetaWearLink> link;
  BoardIdentity id;
  try {
    link = connect(a);
    id = session.setUp(*link);
    const int64_t until = monotonicNs() + static_cast<int64_t>(seconds * 1e9);
    LinkPacket p;
    while (monotonicNs() < until)
      if (link->read(&p, 100)) session.process(p, sink);
    session.stop(*link);
  } catch (const LinkError& e) {
    std::fprintf(stderr, "trocar imu-probe: cannot reach %s: %s\n", c.name.c_str(), e.what());
    return 2;
  }
  Probe r = summarise(sink, session.counters(), seconds);
  r.link = link->describe();
  r.id = id;
  if (a.has("json")) {
    printJson(r, sink);
  } else {
    printText(r, sink, seconds);
  }
  return 0;
}

}  // namespace trocar::cli
