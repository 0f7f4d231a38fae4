#include "drivers/metamotion/usb_framing.h"

#include <cstring>

namespace trocar {

size_t usbFrame(const uint8_t* payload, size_t size, uint8_t* out) {
  if (size == 0 || size > kMaxPacket) return 0;
  out[0] = kUsbFrameStart;
  out[1] = static_cast<uint8_t>(size);
  std::memcpy(out + 2, payload, size);
  out[size + 2] = kUsbFrameEnd;
  return size + 3;
}

bool UsbDeframer::push(uint8_t b, uint8_t* payload_size) {
  if (have_ == 0) {
    if (b == kUsbFrameStart) {
      buf_[have_++] = b;
    } else {
      ++counters_.skipped_bytes;
    }
    return false;
  }
  if (have_ == 1 && (b == 0 || b > kMaxPacket)) {
    falseStart(b);
    return false;
  }
  const size_t end_at = static_cast<size_t>(buf_[1]) + 2;  // index of the end byte
  if (have_ < end_at) {
    buf_[have_++] = b;
    return false;
  }
  if (b != kUsbFrameEnd) {
    falseStart(b);
    return false;
  }
  *payload_size = buf_[1];
  have_ = 0;
  ++counters_.frames;
  return true;
}

void UsbDeframer::falseStart(uint8_t b) {
  ++counters_.malformed;
  ++counters_.skipped_bytes;  // its 0x1F; the rest is scanned again and counted then
  // New replay: what followed the 0x1F, this byte, then what was still waiting for a rescan.
  // At most have_ + (replay_len_ - replay_pos_) <= kUsbMaxFrame bytes: a rescan never grows.
  uint8_t next[kUsbMaxFrame * 2];
  size_t n = 0;
  for (size_t i = 1; i < have_; ++i) next[n++] = buf_[i];
  next[n++] = b;
  for (size_t i = replay_pos_; i < replay_len_; ++i) next[n++] = replay_[i];
  have_ = 0;
  std::memcpy(replay_, next, n);
  replay_len_ = n;
  replay_pos_ = 0;
}

namespace {

bool isSeparator(char c) { return c == ' ' || c == '\t' || c == ','; }

}  // namespace

bool parseUsbIdentity(const std::string& line, MwUsbIdentity* out) {
  size_t end = line.size();
  while (end > 0 && (line[end - 1] == '\n' || line[end - 1] == '\r')) --end;
  for (size_t i = 0; i < end; ++i) {
    const auto c = static_cast<unsigned char>(line[i]);
    if ((c < 0x20 && c != '\t') || c > 0x7E) return false;
  }
  std::string fields[16];
  size_t count = 0;
  for (size_t i = 0; i < end;) {
    if (isSeparator(line[i])) {
      ++i;
      continue;
    }
    size_t j = i;
    while (j < end && !isSeparator(line[j])) ++j;
    if (count == 16) return false;
    fields[count++] = line.substr(i, j - i);
    i = j;
  }
  if (count < 6) return false;
  MwUsbIdentity id;
  id.manufacturer = fields[0];
  for (size_t i = 1; i + 4 < count; ++i) {
    if (!id.model_name.empty()) id.model_name += ' ';
    id.model_name += fields[i];
  }
  id.model_number = fields[count - 4];
  id.hardware = fields[count - 3];
  id.firmware = fields[count - 2];
  id.serial = fields[count - 1];
  *out = std::move(id);
  return true;
}

}  // namespace trocar
