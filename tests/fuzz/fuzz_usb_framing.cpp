// libFuzzer target for the MetaMotion S's USB deframer (usb_framing.h). The first byte picks
// how the rest is cut into chunks. Checked: every payload has 1..kMaxPacket bytes; re-framing
// it decodes to itself; the payloads and counters do not depend on the chunking; every byte
// fed is in a frame, skipped, or still buffered.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "drivers/metamotion/usb_framing.h"

namespace {

void check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "fuzz_usb_framing: %s\n", what);
    std::abort();
  }
}

struct Run {
  trocar::UsbDeframer d;
  std::vector<std::vector<uint8_t>> payloads;
  size_t framed_bytes = 0;
  void feed(const uint8_t* b, size_t n) {
    d.feed(b, n, [&](const uint8_t* p, uint8_t size) {
      check(size >= 1 && size <= trocar::kMaxPacket, "payload size out of 1..20");
      payloads.emplace_back(p, p + size);
      framed_bytes += size + 3u;
    });
  }
};

void checkReframes(const std::vector<uint8_t>& payload) {
  uint8_t frame[trocar::kUsbMaxFrame];
  const size_t n = trocar::usbFrame(payload.data(), payload.size(), frame);
  check(n == payload.size() + 3, "usbFrame size");
  Run again;
  again.feed(frame, n);
  check(again.payloads.size() == 1 && again.payloads[0] == payload, "re-framing round trip");
  check(again.d.counters().malformed == 0 && again.d.idle(), "re-framed frame left state");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const uint8_t* stream = data + 1;
  const size_t n = size - 1;

  Run whole;
  whole.feed(stream, n);

  Run chunked;
  uint32_t rng = data[0] * 2654435761u + 1;
  for (size_t at = 0; at < n;) {
    rng = rng * 1664525u + 1013904223u;
    const size_t len = std::min<size_t>(n - at, 1 + (rng >> 24) % 32);
    chunked.feed(stream + at, len);
    at += len;
  }

  check(whole.payloads == chunked.payloads, "payloads depend on chunking");
  const auto& a = whole.d.counters();
  const auto& b = chunked.d.counters();
  check(a.frames == b.frames && a.malformed == b.malformed && a.skipped_bytes == b.skipped_bytes,
        "counters depend on chunking");
  check(a.frames == whole.payloads.size(), "frames counter");
  check(whole.framed_bytes + a.skipped_bytes + whole.d.buffered() == n, "byte accounting");
  for (const auto& p : whole.payloads) checkReframes(p);
  return 0;
}
