#pragma once
// The MetaMotion S's USB serial framing: every MetaWear packet, either way, travels as
//   0x1F, len, payload[len], 0x0A
// with no escaping, so a decoder goes by the length byte and resynchronises on the next 0x1F
// after anything that does not end in 0x0A (MetaWear-SDK-Cpp, the USB serial connection).
// The payload is exactly what the GATT characteristics carry (≤ 20 bytes in practice; a length
// above kMaxPacket is counted as malformed and skipped). No I/O.
#include <cstddef>
#include <cstdint>
#include <string>

#include "drivers/metamotion/metawear_link.h"

namespace trocar {

constexpr uint8_t kUsbFrameStart = 0x1F, kUsbFrameEnd = 0x0A;

/// Writes the frame of `payload` into out (room for size + 3 bytes); returns the frame's size,
/// 0 if size is 0 or above kMaxPacket.
size_t usbFrame(const uint8_t* payload, size_t size, uint8_t* out);

struct UsbDeframerCounters {
  uint64_t frames = 0, malformed = 0, skipped_bytes = 0;
};

/// Streaming decoder: feed it what read() returned, in any chunks; it calls on_frame for every
/// complete, well-formed frame. Allocation-free.
class UsbDeframer {
 public:
  /// Consumes bytes; for each complete frame calls sink(payload, size).
  template <class Sink>
  void feed(const uint8_t* bytes, size_t n, Sink&& sink) {
    for (size_t i = 0; i < n; ++i) {
      uint8_t payload_size = 0;
      if (push(bytes[i], &payload_size)) sink(buf_ + 2, payload_size);
    }
  }
  const UsbDeframerCounters& counters() const { return counters_; }
  void reset() { have_ = 0; }

 private:
  /// One byte; true when it completed a frame (payload at buf_ + 2, size *payload_size).
  bool push(uint8_t b, uint8_t* payload_size);

  uint8_t buf_[kMaxPacket + 3] = {};
  size_t have_ = 0;
  UsbDeframerCounters counters_;
};

/// The MetaMotion S's reply to "?\n" over USB: one line of six comma-separated fields
/// (manufacturer, model name, model number, hardware, firmware, serial).
struct MwUsbIdentity {
  std::string manufacturer, model_name, model_number, hardware, firmware, serial;
};
/// False when the line does not hold six fields.
bool parseUsbIdentity(const std::string& line, MwUsbIdentity* out);

}  // namespace trocar
