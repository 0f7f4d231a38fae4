#pragma once
// OpenIGTLink version-1 messages, our own encoder and decoder (docs/openigtlink.md).
//   header, 58 bytes, big-endian: version u16 (1) | type char[12] | device name char[20] |
//     timestamp u64 (32.32 Unix time, 0 = none) | body size u64 | CRC-64/ECMA-182 of the body
//   TRANSFORM body, 48 bytes: 12 float32, upper 3x4 column-major (R11 R21 R31 ... TX TY TZ), mm
//   POSITION body, 28 bytes: 7 float32, x y z (mm), ox oy oz ow (unit quaternion)
// Encoders write into a caller's fixed buffer and never allocate or throw, so the odometry
// thread can call them. Decoders return an error code, never throw (used by `trocar listen`).
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "core/geometry/se3.h"

namespace trocar {

inline constexpr size_t kIgtlHeaderSize = 58;
inline constexpr size_t kIgtlTypeSize = 12;
inline constexpr size_t kIgtlDeviceNameSize = 20;
inline constexpr size_t kIgtlTransformBodySize = 48;
inline constexpr size_t kIgtlPositionBodySize = 28;
inline constexpr size_t kIgtlTransformMessageSize = kIgtlHeaderSize + kIgtlTransformBodySize;
inline constexpr size_t kIgtlPositionMessageSize = kIgtlHeaderSize + kIgtlPositionBodySize;
/// Default device names (docs/openigtlink.md). "CameraToTrocar" is T_w_c in PLUS's "FromToTo"
/// form (w is the trocar frame), so PLUS's OpenIGTLinkTracker reads it as tool "Camera".
inline constexpr const char* kIgtlDeviceCamera = "CameraToTrocar";
inline constexpr const char* kIgtlDeviceTrocarPoint = "TrocarPoint";

using IgtlTransformBuffer = std::array<uint8_t, kIgtlTransformMessageSize>;
using IgtlPositionBuffer = std::array<uint8_t, kIgtlPositionMessageSize>;

/// CRC-64/ECMA-182 (poly 0x42F0E1EBA9EA3693, MSB first, init 0, no final xor), table-driven.
/// Pass the previous result as `crc` to continue over a further chunk.
uint64_t crc64Ecma182(std::span<const uint8_t> bytes, uint64_t crc = 0) noexcept;

/// Writes a TRANSFORM message for `T_a_b` (rotation, translation in metres -> mm in the body).
/// `device_name` longer than 20 bytes is truncated (the field has no room for more).
/// `timestamp` is 32.32 Unix time (IgtlClock::toIgtl). Returns the message size (106).
size_t encodeIgtlTransform(std::string_view device_name, uint64_t timestamp, const SE3d& T_a_b,
                           IgtlTransformBuffer* out) noexcept;

/// Writes a POSITION message: `p` in metres (-> mm), orientation `R` (identity for a bare point).
size_t encodeIgtlPosition(std::string_view device_name, uint64_t timestamp,
                          const Eigen::Vector3d& p, const SO3d& R,
                          IgtlPositionBuffer* out) noexcept;

enum class IgtlDecodeError {
  kOk,
  kTooShort,            ///< fewer than 58 bytes, or fewer than header + body size
  kTooLong,             ///< more bytes than header + body size (a datagram must be one message)
  kUnsupportedVersion,  ///< header version other than 1
  kBadCrc,              ///< CRC-64 of the body does not match the header
  kWrongType,           ///< type is not the one asked for
  kBadBodySize,         ///< body size does not fit the type (e.g. TRANSFORM != 48)
  kNotFinite,           ///< a body value is NaN or infinite
};
const char* toString(IgtlDecodeError e);

struct IgtlHeader {
  uint16_t version = 0;
  char type[kIgtlTypeSize + 1] = {};               ///< zero-terminated copy
  char device_name[kIgtlDeviceNameSize + 1] = {};  ///< zero-terminated copy
  uint64_t timestamp = 0;                          ///< 32.32 Unix time, 0 = none
  uint64_t body_size = 0;
  uint64_t crc = 0;
};

/// Parses the 58-byte header only (no CRC check; the body may not have arrived yet).
IgtlDecodeError decodeIgtlHeader(std::span<const uint8_t> bytes, IgtlHeader* out);

struct IgtlTransform {
  IgtlHeader header;
  Eigen::Matrix<float, 3, 4> matrix_mm;  ///< as sent: [R | t], t in mm
  SE3d T_a_b;                            ///< nearest rotation, t in metres
};

struct IgtlPosition {
  IgtlHeader header;
  Eigen::Vector3d p_m = Eigen::Vector3d::Zero();     ///< metres
  Eigen::Vector4f q_xyzw = Eigen::Vector4f::Zero();  ///< as sent
};

/// Decodes exactly one message (header + body): version 1, CRC, type and body size checked.
IgtlDecodeError decodeIgtlTransform(std::span<const uint8_t> message, IgtlTransform* out);
IgtlDecodeError decodeIgtlPosition(std::span<const uint8_t> message, IgtlPosition* out);

}  // namespace trocar
