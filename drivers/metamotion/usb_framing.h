#pragma once
// The MetaMotion S's USB serial framing: every MetaWear packet, either way, travels as
//   0x1F, len, payload[len], 0x0A
// with no escaping, so a decoder goes by the length byte and resynchronises on the next 0x1F
// after anything that does not end in 0x0A. Source: MbientLab's MetaWear-SDK-Python,
// mbientlab/metawear/metawear.py, class MetaWearUSB (_write frames [0x1f, len] + cmd + ['\n'];
// _bin_cmd_decode reads by the length byte and checks nothing). We check more: a length of 0
// or above kMaxPacket, or a wrong end byte, is a false start, counted as malformed, and the
// bytes after its 0x1F are scanned again, so a real frame that began inside it is not lost.
// The payload is exactly what the GATT characteristics carry (≤ 20 bytes). No I/O.
#include <cstddef>
#include <cstdint>
#include <string>

#include "drivers/metamotion/metawear_link.h"

namespace trocar {

constexpr uint8_t kUsbFrameStart = 0x1F, kUsbFrameEnd = 0x0A;
constexpr size_t kUsbMaxFrame = kMaxPacket + 3;

/// Writes the frame of `payload` into out (room for size + 3 bytes); returns the frame's size,
/// 0 if size is 0 or above kMaxPacket.
size_t usbFrame(const uint8_t* payload, size_t size, uint8_t* out);

/// Every byte fed is, eventually, in exactly one of: a frame (size + 3), skipped_bytes, or
/// still buffered (buffered()). malformed counts false starts.
struct UsbDeframerCounters {
  uint64_t frames = 0, malformed = 0, skipped_bytes = 0;
};

/// Streaming decoder: feed it what read() returned, in any chunks; it calls sink for every
/// complete, well-formed frame, in stream order. Allocation-free.
class UsbDeframer {
 public:
  /// Consumes bytes; for each complete frame calls sink(payload, size). The payload is valid
  /// only during the call.
  template <class Sink>
  void feed(const uint8_t* bytes, size_t n, Sink&& sink) {
    for (size_t i = 0; i < n; ++i) {
      uint8_t payload_size = 0;
      if (push(bytes[i], &payload_size)) sink(buf_ + 2, payload_size);
      // A false start left bytes to scan again (push refills replay_ if they fail again).
      while (replay_pos_ < replay_len_) {
        if (push(replay_[replay_pos_++], &payload_size)) sink(buf_ + 2, payload_size);
      }
    }
  }
  const UsbDeframerCounters& counters() const { return counters_; }
  /// Between frames: the next byte is either a 0x1F or not part of any frame.
  bool idle() const { return have_ == 0; }
  /// Bytes of an unfinished frame held back.
  size_t buffered() const { return have_; }
  void reset() { have_ = replay_len_ = replay_pos_ = 0; }

 private:
  /// One byte; true when it completed a frame (payload at buf_ + 2, size *payload_size).
  bool push(uint8_t b, uint8_t* payload_size);
  /// A false start ending at b: drops its 0x1F and queues the rest (and b) for a rescan.
  void falseStart(uint8_t b);

  uint8_t buf_[kUsbMaxFrame] = {};
  size_t have_ = 0;
  uint8_t replay_[kUsbMaxFrame] = {};
  size_t replay_len_ = 0, replay_pos_ = 0;
  UsbDeframerCounters counters_;
};

/// The MetaMotion S's reply to "?\n" over USB: one line of six space-separated fields,
/// manufacturer, model name, model number, hardware, firmware, serial (MetaWear-SDK-Python,
/// MetaWearUSB.connect_async: `id_str.split(" ")` zipped with those six names). Not confirmed
/// on a board here, so the parser is lenient: spaces, tabs or commas separate; more than six
/// fields make the middle ones the model name ("MetaMotion S").
struct MwUsbIdentity {
  std::string manufacturer, model_name, model_number, hardware, firmware, serial;
};
/// False when the line (trailing "\r\n" allowed) holds fewer than six fields or a byte that is
/// not printable ASCII.
bool parseUsbIdentity(const std::string& line, MwUsbIdentity* out);

}  // namespace trocar
