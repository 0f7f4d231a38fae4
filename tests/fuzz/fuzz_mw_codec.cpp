// libFuzzer: the input drives a MetaWear codec through discovery replies, a configuration and
// then notifications; the same packets go to a board emulator as commands. Neither may crash,
// and what the codec reports must be consistent.
//
// Input, read from the front (so a seed can be written by hand):
//   7 × discovery reply: kind byte (0 absent, 1 malformed 3 bytes, else present: impl, rev bytes)
//   config: accel rate, accel range, gyro rate, gyro range, mag rate, xy reps, z reps, packed-from
//           (indices into the values offered; past the end: off, or a value no chip offers)
//   then packets: length byte (0 ... 24), that many bytes, until the input ends.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <stdexcept>

#include "drivers/metamotion/board_emulator.h"
#include "drivers/metamotion/metawear_codec.h"

namespace {

using trocar::MwDecoded;
using trocar::MwModule;
using trocar::MwPacket;

struct Reader {
  const uint8_t* p;
  size_t n;
  uint8_t byte() {
    if (!n) return 0;
    --n;
    return *p++;
  }
};

/// A value from `offered` by index; one past: 0 (off); beyond: something odd.
template <size_t N>
double pick(const double (&offered)[N], uint8_t i) {
  if (i < N) return offered[i];
  if (i == N) return 0.0;
  return double(i) * 1.7;
}

void discover(Reader& r, trocar::MetaWearCodec& c) {
  for (const MwPacket& q : trocar::MetaWearCodec::discovery()) {
    uint8_t reply[4] = {q.data[0], 0x80, 0, 0};
    const uint8_t kind = r.byte();
    size_t len = 4;
    if (kind == 0) len = 2;
    else if (kind == 1) len = 3;
    reply[2] = len == 4 ? r.byte() : 0;
    reply[3] = len == 4 ? r.byte() : 0;
    c.decode(reply, len, nullptr);
  }
}

trocar::MwStreamConfig config(Reader& r) {
  static const double kAccelHz[] = {12.5, 25, 50, 100, 200, 400, 800, 1600};
  static const double kAccelG[] = {2, 4, 8, 16};
  static const double kGyroHz[] = {25, 50, 100, 200, 400, 800, 1600, 3200};
  static const double kGyroDps[] = {125, 250, 500, 1000, 2000};
  static const double kMagHz[] = {2, 6, 8, 10, 15, 20, 25, 30};
  static const double kPackedFrom[] = {25, 100, 200, 400};
  trocar::MwStreamConfig c;
  c.accel_hz = pick(kAccelHz, r.byte());
  c.accel_range_g = pick(kAccelG, r.byte());
  c.gyro_hz = pick(kGyroHz, r.byte());
  c.gyro_range_dps = pick(kGyroDps, r.byte());
  c.mag_hz = pick(kMagHz, r.byte());
  c.mag_xy_reps = r.byte() * 2 - 1;  // 5: 9 (regular); 0: refused
  c.mag_z_reps = r.byte() * 2 - 15;  // 15: 15; 0 and 255: refused
  c.packed_from_hz = pick(kPackedFrom, r.byte());
  return c;
}

void check(bool ok) {
  if (!ok) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Reader r{data, size};
  trocar::MetaWearCodec codec;
  discover(r, codec);
  const trocar::MwStreamConfig cfg = config(r);
  bool configured = false;
  try {
    for (const MwPacket& p : codec.configure(cfg)) check(p.size >= 3 && p.size <= 20);
    configured = true;
  } catch (const std::invalid_argument&) {
  }
  (void)codec.teardown();
  (void)codec.start();
  (void)codec.stop();
  (void)codec.connectionParameters(size ? double(data[0]) * 0.3 - 5 : 7.5);

  // The emulator hears the same bytes as commands; it must shrug off whatever they are.
  trocar::DeliverySpec usb;
  usb.interval_ns = 0;
  trocar::MetaWearBoardEmulator board(trocar::EmulatedBoardSpec{}, nullptr, usb);
  std::vector<MwPacket> out;
  uint64_t decoded = codec.counters().samples + codec.counters().discovery +
                     codec.counters().other + codec.counters().unknown +
                     codec.counters().malformed;
  int64_t t = 0;
  while (r.n) {
    uint8_t pkt[24] = {};
    const size_t len = r.byte() % 25;
    for (size_t i = 0; i < len; ++i) pkt[i] = r.byte();
    trocar::MwSamples s;
    const MwDecoded d = codec.decode(pkt, len, &s);
    ++decoded;
    if (d == MwDecoded::kSamples) {
      check(configured && (s.count == 1 || s.count == 3) && (len == 8 || len == 20));
      for (int i = 0; i < s.count; ++i)
        for (double v : s.xyz[size_t(i)]) check(std::isfinite(v) && std::fabs(v) < 1e5);
    }
    board.command(pkt, len, t += 1'000'000);
    board.advance(t, &out);
  }
  const trocar::MwCodecCounters& k = codec.counters();
  check(k.samples + k.discovery + k.other + k.unknown + k.malformed == decoded);
  for (const MwPacket& p : out) check(p.size >= 2 && p.size <= 20);
  return 0;
}
