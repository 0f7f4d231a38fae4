// Our OpenIGTLink encoder/decoder against Debian's libopenigtlink as the independent oracle.
#include <gtest/gtest.h>
#include <igtlMessageHeader.h>
#include <igtlPositionMessage.h>
#include <igtlTransformMessage.h>
#include <time.h>

#include <cmath>
#include <cstring>
#include <random>
#include <string>

#include "core/publish/igtl_clock.h"
#include "core/publish/igtl_codec.h"
#include "igtl_oracle.h"

namespace trocar {
namespace {

using igtl_test::randomPose;
using igtl_test::unpackWithLibigtl;

TEST(IgtlCrc, CheckValue) {
  const char* s = "123456789";
  EXPECT_EQ(crc64Ecma182({reinterpret_cast<const uint8_t*>(s), 9}), 0x6C40DF5F0B497347ull);
  EXPECT_EQ(crc64Ecma182({}), 0ull);
  // Chunked == whole.
  const uint64_t head = crc64Ecma182({reinterpret_cast<const uint8_t*>(s), 4});
  EXPECT_EQ(crc64Ecma182({reinterpret_cast<const uint8_t*>(s) + 4, 5}, head),
            0x6C40DF5F0B497347ull);
}

TEST(IgtlCodec, TransformLayout) {
  // Translation (1, 2, 3) m and a known rotation: body must be R column-major then t in mm.
  const SE3d T(SO3d::exp(Eigen::Vector3d(0, 0, M_PI / 2)), Eigen::Vector3d(1, 2, 3));
  IgtlTransformBuffer buf;
  ASSERT_EQ(encodeIgtlTransform("TrocarCamera", 0x0102030405060708ull, T, &buf), 106u);
  EXPECT_EQ(buf[0], 0);
  EXPECT_EQ(buf[1], 1);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(&buf[2])), "TRANSFORM");
  for (size_t i = 2 + 9; i < 14; ++i) EXPECT_EQ(buf[i], 0) << i;
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(&buf[14])), "TrocarCamera");
  for (int i = 0; i < 8; ++i) EXPECT_EQ(buf[34 + i], i + 1);
  for (int i = 0; i < 7; ++i) EXPECT_EQ(buf[42 + i], 0);
  EXPECT_EQ(buf[49], 48);
  auto f32 = [&](int k) {
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v = (v << 8) | buf[58 + 4 * k + i];
    float f;
    std::memcpy(&f, &v, 4);
    return f;
  };
  // Rz(90°): R = [[0,-1,0],[1,0,0],[0,0,1]] -> R11 R21 R31 = 0 1 0, R12 R22 R32 = -1 0 0.
  EXPECT_NEAR(f32(0), 0, 1e-7);
  EXPECT_NEAR(f32(1), 1, 1e-7);
  EXPECT_NEAR(f32(3), -1, 1e-7);
  EXPECT_NEAR(f32(8), 1, 1e-7);
  EXPECT_EQ(f32(9), 1000.0f);
  EXPECT_EQ(f32(10), 2000.0f);
  EXPECT_EQ(f32(11), 3000.0f);
}

TEST(IgtlCodec, LibigtlDecodesOurTransform) {
  std::mt19937 rng(7);
  for (int k = 0; k < 200; ++k) {
    const SE3d T_w_c = randomPose(rng);
    const uint64_t stamp = (uint64_t(1'700'000'000 + k) << 32) | uint64_t(rng());
    IgtlTransformBuffer buf;
    encodeIgtlTransform("TrocarCamera", stamp, T_w_c, &buf);
    igtl_test::expectSame(unpackWithLibigtl(buf.data(), buf.size()), "TrocarCamera", stamp, T_w_c);
  }
}

TEST(IgtlCodec, LibigtlRejectsCorruptedBody) {
  // The oracle must be able to fail: one flipped body bit breaks its CRC check.
  IgtlTransformBuffer buf;
  encodeIgtlTransform("TrocarCamera", 1, SE3d(), &buf);
  buf[70] ^= 0x10;
  EXPECT_FALSE(unpackWithLibigtl(buf.data(), buf.size()).body_ok);
}

TEST(IgtlCodec, OurDecoderReadsLibigtlTransform) {
  std::mt19937 rng(11);
  for (int k = 0; k < 50; ++k) {
    const SE3d T = randomPose(rng);
    const Eigen::Matrix4d M = T.matrix();
    igtl::Matrix4x4 m;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) m[r][c] = float(c == 3 && r < 3 ? M(r, c) * 1000.0 : M(r, c));
    igtl::TransformMessage::Pointer msg = igtl::TransformMessage::New();
    msg->SetDeviceName("PlusToolToReference");
    msg->SetMatrix(m);
    msg->SetTimeStamp(1'700'000'123u + unsigned(k), 0x80000000u);
    msg->Pack();
    const std::span<const uint8_t> bytes(static_cast<const uint8_t*>(msg->GetPackPointer()),
                                         size_t(msg->GetPackSize()));
    IgtlTransform out;
    ASSERT_EQ(decodeIgtlTransform(bytes, &out), IgtlDecodeError::kOk);
    EXPECT_STREQ(out.header.device_name, "PlusToolToReference");
    EXPECT_EQ(out.header.timestamp, (uint64_t(1'700'000'123u + unsigned(k)) << 32) | 0x80000000u);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) EXPECT_EQ(out.matrix_mm(r, c), m[r][c]);
    EXPECT_LT((out.T_a_b.translation() - T.translation()).norm(), 1e-6);
    EXPECT_LT((out.T_a_b.so3().matrix() - T.so3().matrix()).norm(), 1e-6);
  }
}

TEST(IgtlCodec, RoundTripThroughOurDecoder) {
  const SE3d T(SO3d::exp(Eigen::Vector3d(0.3, -0.2, 0.1)), Eigen::Vector3d(0.01, -0.02, 0.15));
  IgtlTransformBuffer buf;
  encodeIgtlTransform("TrocarCamera", 42, T, &buf);
  IgtlTransform out;
  ASSERT_EQ(decodeIgtlTransform(buf, &out), IgtlDecodeError::kOk);
  EXPECT_STREQ(out.header.type, "TRANSFORM");
  EXPECT_EQ(out.header.timestamp, 42u);
  EXPECT_LT((out.T_a_b.translation() - T.translation()).norm(), 1e-7);  // float mm: ~10 nm
  EXPECT_LT((out.T_a_b.so3().matrix() - T.so3().matrix()).norm(), 1e-6);
}

TEST(IgtlCodec, DecoderErrors) {
  IgtlTransformBuffer good;
  encodeIgtlTransform("TrocarCamera", 42, SE3d(), &good);
  IgtlTransform out;
  const std::span<const uint8_t> all(good);
  EXPECT_EQ(decodeIgtlTransform(all.first(57), &out), IgtlDecodeError::kTooShort);
  EXPECT_EQ(decodeIgtlTransform(all.first(105), &out), IgtlDecodeError::kTooShort);
  std::array<uint8_t, 107> longer{};
  std::memcpy(longer.data(), good.data(), good.size());
  EXPECT_EQ(decodeIgtlTransform(longer, &out), IgtlDecodeError::kTooLong);

  IgtlTransformBuffer bad = good;
  bad[100] ^= 1;
  EXPECT_EQ(decodeIgtlTransform(bad, &out), IgtlDecodeError::kBadCrc);
  bad = good;
  bad[1] = 2;
  EXPECT_EQ(decodeIgtlTransform(bad, &out), IgtlDecodeError::kUnsupportedVersion);
  bad = good;
  std::memcpy(&bad[2], "POSITION\0\0\0\0", 12);  // body (and CRC) untouched
  EXPECT_EQ(decodeIgtlTransform(bad, &out), IgtlDecodeError::kWrongType);

  IgtlPositionBuffer pos;
  encodeIgtlPosition("TrocarPoint", 1, Eigen::Vector3d::Zero(), SO3d(), &pos);
  std::memcpy(&pos[2], "TRANSFORM\0\0\0", 12);
  EXPECT_EQ(decodeIgtlTransform(pos, &out), IgtlDecodeError::kBadBodySize);

  IgtlTransformBuffer nan;
  encodeIgtlTransform("X", 1, SE3d(SO3d(), Eigen::Vector3d(NAN, 0, 0)), &nan);
  EXPECT_EQ(decodeIgtlTransform(nan, &out), IgtlDecodeError::kNotFinite);
  EXPECT_STRNE(toString(IgtlDecodeError::kBadCrc), toString(IgtlDecodeError::kOk));
}

TEST(IgtlCodec, DeviceNameFillsOrIsTruncated) {
  IgtlTransformBuffer buf;
  IgtlTransform out;
  encodeIgtlTransform("ABCDEFGHIJKLMNOPQRST", 1, SE3d(), &buf);  // exactly 20: no terminator
  ASSERT_EQ(decodeIgtlTransform(buf, &out), IgtlDecodeError::kOk);
  EXPECT_STREQ(out.header.device_name, "ABCDEFGHIJKLMNOPQRST");
  EXPECT_EQ(unpackWithLibigtl(buf.data(), buf.size()).device, "ABCDEFGHIJKLMNOPQRST");
  encodeIgtlTransform("ABCDEFGHIJKLMNOPQRSTUVWXYZ", 1, SE3d(), &buf);
  ASSERT_EQ(decodeIgtlTransform(buf, &out), IgtlDecodeError::kOk);
  EXPECT_STREQ(out.header.device_name, "ABCDEFGHIJKLMNOPQRST");
}

TEST(IgtlCodec, LibigtlDecodesOurPosition) {
  const Eigen::Vector3d p(0.012, -0.034, 0.25);
  const SO3d R = SO3d::exp(Eigen::Vector3d(0.1, 0.2, 0.3));
  IgtlPositionBuffer buf;
  ASSERT_EQ(encodeIgtlPosition("TrocarPoint", 7ull << 32, p, R, &buf), 86u);
  igtl::MessageHeader::Pointer h = igtl::MessageHeader::New();
  h->InitPack();
  std::memcpy(h->GetPackPointer(), buf.data(), kIgtlHeaderSize);
  h->Unpack();
  EXPECT_STREQ(h->GetDeviceType(), "POSITION");
  igtl::PositionMessage::Pointer m = igtl::PositionMessage::New();
  m->SetMessageHeader(h);
  m->AllocatePack();
  ASSERT_EQ(size_t(m->GetPackBodySize()), kIgtlPositionBodySize);
  std::memcpy(m->GetPackBodyPointer(), buf.data() + kIgtlHeaderSize, kIgtlPositionBodySize);
  ASSERT_TRUE(m->Unpack(1) & igtl::MessageHeader::UNPACK_BODY);
  EXPECT_STREQ(m->GetDeviceName(), "TrocarPoint");
  float pos[3], quat[4];
  m->GetPosition(pos);
  m->GetQuaternion(quat);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(pos[i], float(p[i] * 1000.0));
  const Eigen::Quaterniond& q = R.quaternion();
  EXPECT_EQ(quat[0], float(q.x()));
  EXPECT_EQ(quat[1], float(q.y()));
  EXPECT_EQ(quat[2], float(q.z()));
  EXPECT_EQ(quat[3], float(q.w()));
  IgtlPosition ours;
  ASSERT_EQ(decodeIgtlPosition(buf, &ours), IgtlDecodeError::kOk);
  EXPECT_LT((ours.p_m - p).norm(), 1e-7);
}

// --- time -------------------------------------------------------------------------------------

TEST(IgtlClock, ExactPoints) {
  EXPECT_EQ(IgtlClock::unixNsToIgtl(1'000'000'000), 1ull << 32);
  EXPECT_EQ(IgtlClock::unixNsToIgtl(1'500'000'000), (1ull << 32) | 0x80000000ull);
  EXPECT_EQ(IgtlClock::unixNsToIgtl(1'250'000'000), (1ull << 32) | 0x40000000ull);
  // 1 ns = 4.294967296 units of 2^-32 s -> 4; 999999999 ns -> 4294967291.70 -> ...292.
  EXPECT_EQ(IgtlClock::unixNsToIgtl(1'000'000'001), (1ull << 32) | 4u);
  EXPECT_EQ(IgtlClock::unixNsToIgtl(1'999'999'999), (1ull << 32) | 4294967292ull);
  // 27.1 ms = 116'393'613.72 units -> 116'393'614 (rounds up, truncation would give ...613).
  EXPECT_EQ(IgtlClock::unixNsToIgtl(27'100'000) & 0xffffffff, 116'393'614u);
  EXPECT_EQ(IgtlClock::unixNsToIgtl(0), 0u);             // "no timestamp"
  EXPECT_EQ(IgtlClock::unixNsToIgtl(-5), 0u);            // before 1970
  EXPECT_EQ(IgtlClock::unixNsToIgtl(INT64_MAX), ~0ull);  // after 2106
}

TEST(IgtlClock, RoundsToNearestAndRoundTrips) {
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<int64_t> d(1, int64_t(4'000'000'000) * 1'000'000'000);
  for (int k = 0; k < 100000; ++k) {
    const int64_t ns = d(rng);
    const uint64_t s = IgtlClock::unixNsToIgtl(ns);
    EXPECT_EQ(int64_t(s >> 32), ns / 1'000'000'000);
    // |frac - rem 2^32 / 1e9| <= 1/2, in integers: |2 (frac 1e9 - rem 2^32)| <= 1e9.
    // Both products are < 2^62, so int64 holds them exactly.
    const int64_t rem = ns % 1'000'000'000;
    const int64_t err = int64_t(s & 0xffffffff) * 1'000'000'000 - (rem << 32);
    ASSERT_LE(2 * (err < 0 ? -err : err), int64_t(1'000'000'000)) << ns;
    ASSERT_EQ(IgtlClock::igtlToUnixNs(s), ns);  // 2^-32 s < 0.5 ns: lossless
  }
}

TEST(IgtlClock, OffsetMapsMonotonicToRealtime) {
  const IgtlClock fixed(1'700'000'000'000'000'000);
  EXPECT_EQ(fixed.toIgtl(500'000'000), IgtlClock::unixNsToIgtl(1'700'000'000'500'000'000));
  EXPECT_EQ(fixed.fromIgtl(fixed.toIgtl(123'456'789)), 123'456'789);

  IgtlClock clock;
  timespec mono{}, real{};
  clock_gettime(CLOCK_MONOTONIC, &mono);
  clock_gettime(CLOCK_REALTIME, &real);
  const int64_t t_ns = int64_t(mono.tv_sec) * 1'000'000'000 + mono.tv_nsec;
  const int64_t real_ns = int64_t(real.tv_sec) * 1'000'000'000 + real.tv_nsec;
  EXPECT_NEAR(double(IgtlClock::igtlToUnixNs(clock.toIgtl(t_ns)) - real_ns), 0.0, 10e6);
  const int64_t before = clock.offsetNs();
  clock.resample();
  EXPECT_NEAR(double(clock.offsetNs() - before), 0.0, 10e6);
}

}  // namespace
}  // namespace trocar
