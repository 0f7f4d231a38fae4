#include "core/publish/igtl_codec.h"

#include <bit>
#include <cmath>
#include <cstring>

namespace trocar {
namespace {

constexpr uint64_t kCrcPoly = 0x42F0E1EBA9EA3693ull;

constexpr std::array<uint64_t, 256> makeCrcTable() {
  std::array<uint64_t, 256> table{};
  for (uint64_t i = 0; i < 256; ++i) {
    uint64_t crc = i << 56;
    for (int bit = 0; bit < 8; ++bit) crc = (crc & (1ull << 63)) ? (crc << 1) ^ kCrcPoly : crc << 1;
    table[i] = crc;
  }
  return table;
}
// Built at compile time: nothing to initialise at run time, nothing shared to race on.
constexpr std::array<uint64_t, 256> kCrcTable = makeCrcTable();

void putU16(uint8_t* p, uint16_t v) {
  p[0] = uint8_t(v >> 8);
  p[1] = uint8_t(v);
}
void putU64(uint8_t* p, uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = uint8_t(v >> (56 - 8 * i));
}
void putF32(uint8_t* p, float f) {
  const uint32_t v = std::bit_cast<uint32_t>(f);
  for (int i = 0; i < 4; ++i) p[i] = uint8_t(v >> (24 - 8 * i));
}
uint16_t getU16(const uint8_t* p) { return uint16_t((p[0] << 8) | p[1]); }
uint64_t getU64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v = (v << 8) | p[i];
  return v;
}
float getF32(const uint8_t* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v = (v << 8) | p[i];
  return std::bit_cast<float>(v);
}

// Fixed-width text field: copied, zero-padded, truncated to the field (no terminator needed
// when the text fills it, as the protocol allows).
void putText(uint8_t* p, size_t field, std::string_view s) {
  const size_t n = s.size() < field ? s.size() : field;
  std::memset(p, 0, field);
  std::memcpy(p, s.data(), n);
}

// Header for a body already written at out + kIgtlHeaderSize.
void putHeader(uint8_t* out, std::string_view type, std::string_view device_name,
               uint64_t timestamp, size_t body_size) {
  putU16(out, 1);
  putText(out + 2, kIgtlTypeSize, type);
  putText(out + 14, kIgtlDeviceNameSize, device_name);
  putU64(out + 34, timestamp);
  putU64(out + 42, body_size);
  putU64(out + 50, crc64Ecma182({out + kIgtlHeaderSize, body_size}));
}

constexpr double kMmPerM = 1000.0;

// Header, sizes, type and CRC of one whole message whose body must be `body_size` bytes.
IgtlDecodeError checkMessage(std::span<const uint8_t> m, const char* type, size_t body_size,
                             IgtlHeader* h) {
  if (const IgtlDecodeError e = decodeIgtlHeader(m, h); e != IgtlDecodeError::kOk) return e;
  if (m.size() - kIgtlHeaderSize < h->body_size) return IgtlDecodeError::kTooShort;
  if (m.size() - kIgtlHeaderSize > h->body_size) return IgtlDecodeError::kTooLong;
  if (crc64Ecma182(m.subspan(kIgtlHeaderSize)) != h->crc) return IgtlDecodeError::kBadCrc;
  if (std::strcmp(h->type, type) != 0) return IgtlDecodeError::kWrongType;
  if (h->body_size != body_size) return IgtlDecodeError::kBadBodySize;
  return IgtlDecodeError::kOk;
}

}  // namespace

uint64_t crc64Ecma182(std::span<const uint8_t> bytes, uint64_t crc) noexcept {
  for (const uint8_t b : bytes) crc = kCrcTable[((crc >> 56) ^ b) & 0xff] ^ (crc << 8);
  return crc;
}

size_t encodeIgtlTransform(std::string_view device_name, uint64_t timestamp, const SE3d& T_a_b,
                           IgtlTransformBuffer* out) noexcept {
  uint8_t* body = out->data() + kIgtlHeaderSize;
  const Eigen::Matrix3d R = T_a_b.so3().matrix();
  for (int col = 0; col < 3; ++col)
    for (int row = 0; row < 3; ++row) putF32(body + 4 * (3 * col + row), float(R(row, col)));
  for (int i = 0; i < 3; ++i) putF32(body + 36 + 4 * i, float(T_a_b.translation()[i] * kMmPerM));
  putHeader(out->data(), "TRANSFORM", device_name, timestamp, kIgtlTransformBodySize);
  return kIgtlTransformMessageSize;
}

size_t encodeIgtlPosition(std::string_view device_name, uint64_t timestamp,
                          const Eigen::Vector3d& p, const SO3d& R,
                          IgtlPositionBuffer* out) noexcept {
  uint8_t* body = out->data() + kIgtlHeaderSize;
  for (int i = 0; i < 3; ++i) putF32(body + 4 * i, float(p[i] * kMmPerM));
  const Eigen::Quaterniond& q = R.quaternion();
  putF32(body + 12, float(q.x()));
  putF32(body + 16, float(q.y()));
  putF32(body + 20, float(q.z()));
  putF32(body + 24, float(q.w()));
  putHeader(out->data(), "POSITION", device_name, timestamp, kIgtlPositionBodySize);
  return kIgtlPositionMessageSize;
}

const char* toString(IgtlDecodeError e) {
  switch (e) {
    case IgtlDecodeError::kOk:
      return "ok";
    case IgtlDecodeError::kTooShort:
      return "message shorter than its header says";
    case IgtlDecodeError::kTooLong:
      return "message longer than its header says";
    case IgtlDecodeError::kUnsupportedVersion:
      return "unsupported header version (want 1)";
    case IgtlDecodeError::kBadCrc:
      return "body CRC-64 mismatch";
    case IgtlDecodeError::kWrongType:
      return "unexpected message type";
    case IgtlDecodeError::kBadBodySize:
      return "body size does not fit the message type";
    case IgtlDecodeError::kNotFinite:
      return "non-finite value in body";
  }
  return "unknown error";
}

IgtlDecodeError decodeIgtlHeader(std::span<const uint8_t> b, IgtlHeader* h) {
  if (b.size() < kIgtlHeaderSize) return IgtlDecodeError::kTooShort;
  *h = IgtlHeader{};
  h->version = getU16(b.data());
  std::memcpy(h->type, b.data() + 2, kIgtlTypeSize);
  std::memcpy(h->device_name, b.data() + 14, kIgtlDeviceNameSize);
  h->timestamp = getU64(b.data() + 34);
  h->body_size = getU64(b.data() + 42);
  h->crc = getU64(b.data() + 50);
  if (h->version != 1) return IgtlDecodeError::kUnsupportedVersion;
  return IgtlDecodeError::kOk;
}

IgtlDecodeError decodeIgtlTransform(std::span<const uint8_t> m, IgtlTransform* out) {
  if (const IgtlDecodeError e = checkMessage(m, "TRANSFORM", kIgtlTransformBodySize, &out->header);
      e != IgtlDecodeError::kOk)
    return e;
  const uint8_t* body = m.data() + kIgtlHeaderSize;
  for (int col = 0; col < 4; ++col)
    for (int row = 0; row < 3; ++row) out->matrix_mm(row, col) = getF32(body + 4 * (3 * col + row));
  if (!out->matrix_mm.allFinite()) return IgtlDecodeError::kNotFinite;
  const Eigen::Matrix<double, 3, 4> M = out->matrix_mm.cast<double>();
  out->T_a_b = SE3d(SO3d::fromMatrix(M.leftCols<3>()), M.col(3) / kMmPerM);
  return IgtlDecodeError::kOk;
}

IgtlDecodeError decodeIgtlPosition(std::span<const uint8_t> m, IgtlPosition* out) {
  if (const IgtlDecodeError e = checkMessage(m, "POSITION", kIgtlPositionBodySize, &out->header);
      e != IgtlDecodeError::kOk)
    return e;
  const uint8_t* body = m.data() + kIgtlHeaderSize;
  Eigen::Vector3f p_mm;
  for (int i = 0; i < 3; ++i) p_mm[i] = getF32(body + 4 * i);
  for (int i = 0; i < 4; ++i) out->q_xyzw[i] = getF32(body + 12 + 4 * i);
  if (!p_mm.allFinite() || !out->q_xyzw.allFinite()) return IgtlDecodeError::kNotFinite;
  out->p_m = p_mm.cast<double>() / kMmPerM;
  return IgtlDecodeError::kOk;
}

}  // namespace trocar
