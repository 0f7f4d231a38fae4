#pragma once
// Shared by the test_igtl_* binaries: Debian's libopenigtlink as the independent decoder.
#include <gtest/gtest.h>
#include <igtlMessageHeader.h>
#include <igtlTransformMessage.h>

#include <cstring>
#include <random>
#include <string>

#include "core/publish/igtl_codec.h"

namespace trocar::igtl_test {

inline SE3d randomPose(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  SE3d::Tangent xi;
  for (int i = 0; i < 6; ++i) xi[i] = n(rng);
  xi.tail<3>() *= 0.1;  // ~10 cm, a laparoscope's range about the trocar
  return SE3d::exp(xi);
}

/// What libopenigtlink reads from one TRANSFORM message.
struct OracleTransform {
  bool body_ok = false;  ///< Unpack(1) reported UNPACK_BODY: the CRC held
  std::string type, device;
  unsigned sec = 0, frac = 0;
  igtl::Matrix4x4 m;
};

/// Header then body, as a receiver on a stream does, from a message held in memory.
inline OracleTransform unpackWithLibigtl(const uint8_t* bytes, size_t size) {
  OracleTransform o;
  igtl::MessageHeader::Pointer h = igtl::MessageHeader::New();
  h->InitPack();
  EXPECT_EQ(size_t(h->GetPackSize()), kIgtlHeaderSize);
  std::memcpy(h->GetPackPointer(), bytes, kIgtlHeaderSize);
  h->Unpack();
  o.type = h->GetDeviceType();
  EXPECT_EQ(size_t(h->GetBodySizeToRead()), size - kIgtlHeaderSize);
  igtl::TransformMessage::Pointer t = igtl::TransformMessage::New();
  t->SetMessageHeader(h);
  t->AllocatePack();
  EXPECT_EQ(size_t(t->GetPackBodySize()), size - kIgtlHeaderSize);
  std::memcpy(t->GetPackBodyPointer(), bytes + kIgtlHeaderSize, size - kIgtlHeaderSize);
  o.body_ok = (t->Unpack(1) & igtl::MessageHeader::UNPACK_BODY) != 0;
  o.device = t->GetDeviceName();
  t->GetTimeStamp(&o.sec, &o.frac);
  t->GetMatrix(o.m);
  return o;
}

/// Every element as float, translation in mm, the stamp's bits and the device name.
inline void expectSame(const OracleTransform& o, const char* device, uint64_t stamp,
                       const SE3d& T) {
  EXPECT_TRUE(o.body_ok) << "libopenigtlink rejected the CRC";
  EXPECT_EQ(o.type, "TRANSFORM");
  EXPECT_EQ(o.device, device);
  EXPECT_EQ(o.sec, unsigned(stamp >> 32));
  EXPECT_EQ(o.frac, unsigned(stamp & 0xffffffff));
  const Eigen::Matrix3d R = T.so3().matrix();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) EXPECT_EQ(o.m[r][c], float(R(r, c))) << r << c;
    EXPECT_EQ(o.m[r][3], float(T.translation()[r] * 1000.0)) << r;
    EXPECT_EQ(o.m[3][r], 0.0f);
  }
  EXPECT_EQ(o.m[3][3], 1.0f);
}

}  // namespace trocar::igtl_test
